planer: {}
