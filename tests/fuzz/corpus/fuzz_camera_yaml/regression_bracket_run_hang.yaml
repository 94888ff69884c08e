%YAML:1.0trix: !!opencä“matrix
   rows: 3
   dt: d[  [[[[[[[[[[[[[[[[rows: 8
   cols: 1
   dt: d
  ,cv-matri., 2., 0., 4, 0., 0., 1., 0.05s: 3
   cols: 3
   dt: d[  [[[[[[[[[[[[[[[[rows: 8
   cols: 1
   dt: d
  ,cv-matri., 2., 0., 4, 0., 0., 1., 0.05]
