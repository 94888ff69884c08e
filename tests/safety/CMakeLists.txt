# Safety function tests (issue 5). Scenario tests run on a fake clock; expected values come from the formulas.
safetyd_add_gtest(safety_separation_test unit SOURCES separation_test.cpp LIBS safetyd_safety)
safetyd_add_gtest(safety_zones_test unit SOURCES zones_test.cpp LIBS safetyd_safety)
safetyd_add_gtest(safety_monitor_test unit SOURCES monitor_test.cpp diagnostics_test.cpp LIBS safetyd_safety)
safetyd_add_gtest(safety_recorder_test unit SOURCES recorder_test.cpp events_test.cpp LIBS safetyd_safety)
safetyd_add_gtest(safety_image_health_test unit SOURCES image_health_test.cpp LIBS safetyd_vision)
safetyd_add_gtest(safety_alloc_test unit SOURCES alloc_test.cpp LIBS safetyd_safety safetyd_alloc_counter)
# Timing printout for docs/safety.md (not a test; run it from a release build).
add_executable(safety_timing timing_main.cpp)
target_link_libraries(safety_timing PRIVATE safetyd_safety safetyd_warnings)
safetyd_add_gtest(safety_decision_log_test unit SOURCES decision_log_test.cpp LIBS safetyd_safety)
