colors:
  head: [1, 2]
