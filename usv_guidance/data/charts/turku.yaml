# Across an island of the Turku archipelago (real coastline, GSHHG full resolution).
name: turku
origin: {lat: 60.2, lon: 21.5}
charts: [turku_6km.geojson]
chart_margin_m: 1000
start: {lat: 60.192369, lon: 21.479266}
goal: {lat: 60.207631, lon: 21.520734}
