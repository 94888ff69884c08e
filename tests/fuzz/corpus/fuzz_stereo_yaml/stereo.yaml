%YAML:1.0
---
format: safetyd-stereo
version: 1
camera_0:
   model: kannala_brandt4
   image_width: 640
   image_height: 480
   camera_matrix: !!opencv-matrix
      rows: 3
      cols: 3
      dt: d
      data: [ 1.6125000000000000e+02, 0., 3.2106250000000000e+02, 0.,
          1.6087500000000000e+02, 2.3843750000000000e+02, 0., 0., 1. ]
   distortion_coefficients: !!opencv-matrix
      rows: 4
      cols: 1
      dt: d
      data: [ 3.1199999999999999e-02, -6.1199999999999996e-03,
          8.0300000000000000e-04, -5.1400000000000003e-05 ]
   max_incidence_deg: 9.2500000000000000e+01
camera_1:
   model: kannala_brandt4
   image_width: 640
   image_height: 480
   camera_matrix: !!opencv-matrix
      rows: 3
      cols: 3
      dt: d
      data: [ 1.5950000000000000e+02, 0., 3.2106250000000000e+02, 0.,
          1.6087500000000000e+02, 2.3843750000000000e+02, 0., 0., 1. ]
   distortion_coefficients: !!opencv-matrix
      rows: 4
      cols: 1
      dt: d
      data: [ 2.9499999999999998e-02, -6.1199999999999996e-03,
          8.0300000000000000e-04, -5.1400000000000003e-05 ]
   max_incidence_deg: 9.2500000000000000e+01
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 7.9616745069989068e-04, 9.9994968342776147e-01,
       9.9998365041613704e-03, -9.9999968293183461e-01,
       7.9628689472952831e-04, -7.9631343868777820e-06,
       -1.5925472466952800e-05, -9.9998269935431539e-03,
       9.9995000035325698e-01 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 1.5275464991820649e-02, -3.9998792827207286e-01,
       -2.3059501076057032e-03 ]
baseline_m: 4.0028614764940340e-01
rms_px: 4.3209999999999998e-01
T_robot_camera0: !!opencv-matrix
   rows: 4
   cols: 4
   dt: d
   data: [ 1., 0., 0., 2.0000000000000001e-01, 0.,
       9.9995000041666526e-01, -9.9998333341666645e-03,
       1.0000000000000000e-02, 0., 9.9998333341666645e-03,
       9.9995000041666526e-01, 5.0000000000000000e-01, 0., 0., 0., 1. ]
