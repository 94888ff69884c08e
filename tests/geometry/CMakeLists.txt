# Stereo geometry, robot model and distance: pure computation, checked against hand geometry and physics.
safetyd_add_gtest(robot_model_test unit SOURCES robot_model_test.cpp LIBS safetyd_safety safetyd_alloc_counter)
safetyd_add_gtest(stereo_geometry_test unit SOURCES stereo_geometry_test.cpp LIBS safetyd_safety safetyd_alloc_counter)
safetyd_add_gtest(stereo_matcher_test unit SOURCES stereo_matcher_test.cpp epipolar_test.cpp
                  LIBS safetyd_safety safetyd_alloc_counter)
safetyd_add_gtest(robot_mask_test unit SOURCES robot_mask_test.cpp LIBS safetyd_safety safetyd_alloc_counter)
safetyd_add_gtest(mutual_test unit SOURCES mutual_test.cpp LIBS safetyd_vision safetyd_sim safetyd_config)
safetyd_add_gtest(detectability_test unit SOURCES detectability_test.cpp LIBS safetyd_safety)
