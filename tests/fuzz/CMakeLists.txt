# libFuzzer harnesses for every parser of outside input (docs/reliability.md). Built only with SAFETYD_FUZZ
# (cmake --preset fuzz: clang++ 14, ASan+UBSan, coverage in every library).
# Each target becomes a CTest test labelled `fuzz` that runs for a bounded time on its seed corpus
# (tests/fuzz/corpus/<target>/, read only; new inputs go to build/<preset>/fuzz-corpus/<target>/).
# Long runs: tools/fuzz-long.sh TARGET SECONDS.

# Bad input at the edges (issue 9 section 5): unit tests in the normal suite, every preset.
safetyd_add_gtest(edge_input_test unit SOURCES edge_input_test.cpp
                  LIBS safetyd_drivers safetyd_config safetyd_safety safetyd_opencv)
# Same -Wnull-dereference false positive of g++ 12 -O2 through Expected::error() as in tests/drivers.
set_source_files_properties(edge_input_test.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

# ThreadSanitizer runs (tsan preset): the whole test executables that start threads, labelled `tsan`
# (tools/test.sh runs `ctest --preset tsan -L tsan`). They sit here with the fuzz targets because both are the
# reliability evidence of docs/reliability.md.
if(SAFETYD_SANITIZE STREQUAL "thread")
  # pipeline/output/service threads and the control socket (runtime_test), output stage (daemon_rules_test),
  # SPSC ring, event ring and recorder writer thread, CAN and GPIO stop outputs; the per-pair pipeline with the
  # simulator's render thread and the incident writer thread (pipeline_alloc_test).
  set(_tsan_tests spsc_ring_test daemon_rules_test runtime_test safety_recorder_test can_output_test gpio_test
                  pipeline_alloc_test)
  add_custom_target(safetyd_tsan_tests)
  foreach(_t ${_tsan_tests})
    if(TARGET ${_t})
      add_dependencies(safetyd_tsan_tests ${_t})
      add_test(NAME tsan.${_t} COMMAND ${_t})
      set_tests_properties(tsan.${_t} PROPERTIES LABELS tsan TIMEOUT 600
                           ENVIRONMENT "SAFETYD_SOURCE_DIR=${SAFETYD_ROOT};TSAN_OPTIONS=halt_on_error=1 second_deadlock_stack=1 suppressions=${CMAKE_CURRENT_SOURCE_DIR}/tsan.supp")
    endif()
  endforeach()
endif()

if(NOT SAFETYD_FUZZ)
  return()
endif()
add_custom_target(safetyd_fuzz_targets)

set(SAFETYD_FUZZ_SECONDS 15 CACHE STRING "Run time of each fuzz target under ctest -L fuzz")

function(safetyd_add_fuzz name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  # The fuzz preset builds the libraries without -Werror (clang 14 warns where g++, the project's compiler, does
  # not, e.g. -Wdouble-promotion on float members); the harnesses themselves stay warning-free.
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer -Werror)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${F_LIBS} safetyd_warnings)
  target_include_directories(${name} PRIVATE ${SAFETYD_ROOT})
  add_dependencies(safetyd_fuzz_targets ${name})
  set(_work ${CMAKE_BINARY_DIR}/fuzz-corpus/${name})
  file(MAKE_DIRECTORY ${_work} ${CMAKE_BINARY_DIR}/fuzz-artifacts)
  add_test(NAME fuzz.${name}
           # A fixed seed and run count: CI replays the same bounded sequence every time (a slower machine runs a
           # prefix of it), so a red CI means a regression, not a lucky find; long runs (tools/fuzz-long.sh) explore.
           COMMAND ${name} -seed=1 -runs=30000 -max_total_time=${SAFETYD_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=5
                   -print_final_stats=1
                   -artifact_prefix=${CMAKE_BINARY_DIR}/fuzz-artifacts/${name}- ${_work}
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 300
                       ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1;UBSAN_OPTIONS=print_stacktrace=1")
endfunction()

safetyd_add_fuzz(fuzz_can_payload SOURCES fuzz_can_payload.cpp LIBS safetyd_drivers)
safetyd_add_fuzz(fuzz_can_stream SOURCES fuzz_can_stream.cpp LIBS safetyd_drivers)

# Text loaders: one harness source, one executable per loader (FUZZ_LOADER).
set(_loaders daemon_config:1:safetyd_config scenario:2:safetyd_config ros_camera_info:3:safetyd_config
             kalibr_camchain:4:safetyd_config camera_yaml:5:safetyd_config control_request:6:safetyd_daemon
             stereo_yaml:7:safetyd_config)
foreach(_l ${_loaders})
  string(REPLACE ":" ";" _parts ${_l})
  list(GET _parts 0 _n)
  list(GET _parts 1 _id)
  list(GET _parts 2 _lib)
  safetyd_add_fuzz(fuzz_${_n} SOURCES fuzz_text_loaders.cpp LIBS ${_lib})
  target_compile_definitions(fuzz_${_n} PRIVATE FUZZ_LOADER=${_id} SAFETYD_SOURCE_DIR="${SAFETYD_ROOT}")
endforeach()

safetyd_add_fuzz(fuzz_camera_frame SOURCES fuzz_camera_frame.cpp LIBS safetyd_drivers)
# 2^24 pixels (48 MB BGR): a forged header is refused by the decoder, not by libFuzzer's malloc limit.
set_property(TEST fuzz.fuzz_camera_frame APPEND PROPERTY ENVIRONMENT OPENCV_IO_MAX_IMAGE_PIXELS=16777216)

# The decision log reader (safety-eval replay's input).
safetyd_add_fuzz(fuzz_decision_log SOURCES fuzz_decision_log.cpp LIBS safetyd_safety)
