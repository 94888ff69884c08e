# Perception (vision/ background model, morphology, blobs, patterns, tracker, pipeline).
safetyd_add_gtest(perception_background_test unit SOURCES background_model_test.cpp LIBS safetyd_vision)
safetyd_add_gtest(perception_blobs_test unit SOURCES morphology_blobs_test.cpp LIBS safetyd_vision)
safetyd_add_gtest(perception_tracker_test unit SOURCES pattern_tracker_test.cpp LIBS safetyd_vision)
safetyd_add_gtest(perception_pipeline_test unit SOURCES perception_test.cpp LIBS safetyd_vision)
safetyd_add_gtest(perception_alloc_test unit SOURCES perception_alloc_test.cpp LIBS safetyd_vision safetyd_alloc_counter)
# safety-eval's scoring rules (CDnet, simulator labels, coverage).
if(TARGET safety_eval_core)
  safetyd_add_gtest(perception_eval_scoring_test unit SOURCES eval_scoring_test.cpp LIBS safety_eval_core)
endif()
# safety-eval detect end to end: --cdnet on a synthetic CDnet-layout sequence the test writes; --scenario --repeat.
if(TARGET safety-eval)
  safetyd_add_gtest(perception_detect_cdnet_cli_test integration SOURCES detect_cdnet_cli_test.cpp LIBS safetyd_opencv)
  target_compile_definitions(perception_detect_cdnet_cli_test PRIVATE SAFETY_EVAL_BIN="$<TARGET_FILE:safety-eval>"
                                                            SAFETYD_SOURCE_DIR="${SAFETYD_ROOT}")
  add_dependencies(perception_detect_cdnet_cli_test safety-eval)
endif()
# Perception in a crowd, on the soak's generated scene (tests/perception/crowd_recall.sh says why this scene).
if(TARGET safety-eval)
  add_test(NAME perception.crowd_recall
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/crowd_recall.sh $<TARGET_FILE:safety-eval>
                   ${CMAKE_CURRENT_BINARY_DIR}/crowd-recall)
  set_tests_properties(perception.crowd_recall PROPERTIES LABELS integration TIMEOUT 1200)
endif()
# Real frames (label realdata): our F on Wallflower WavingTrees frame 247 against OpenCV MOG2's in the same run.
if(TARGET safety-eval)
  add_test(NAME perception.wallflower_vs_mog2
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/wallflower_vs_mog2.sh $<TARGET_FILE:safety-eval> ${SAFETYD_ROOT})
  set_tests_properties(perception.wallflower_vs_mog2 PROPERTIES LABELS realdata TIMEOUT 600 SKIP_RETURN_CODE 77)
endif()
