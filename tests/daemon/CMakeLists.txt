# The daemon: config schema, SPSC ring, watchdog/readiness rules, output cycle, control protocol (unit); the
# runtime with fake parts and the safetyd binary (integration); the systemd unit and the .deb (integration).
safetyd_add_gtest(daemon_config_test unit SOURCES daemon_config_test.cpp LIBS safetyd_config)
safetyd_add_gtest(spsc_ring_test unit SOURCES spsc_ring_test.cpp LIBS safetyd_daemon)
safetyd_add_gtest(daemon_rules_test unit SOURCES daemon_rules_test.cpp LIBS safetyd_daemon)
safetyd_add_gtest(control_protocol_test unit SOURCES control_protocol_test.cpp LIBS safetyd_daemon)
safetyd_add_gtest(safety_wiring_test unit SOURCES safety_wiring_test.cpp LIBS safetyd_daemon)
safetyd_add_gtest(runtime_test integration SOURCES runtime_test.cpp LIBS safetyd_daemon)
safetyd_add_gtest(pipeline_alloc_test integration SOURCES pipeline_alloc_test.cpp LIBS safetyd_daemon safetyd_alloc_counter)
safetyd_add_gtest(safetyd_binary_test integration SOURCES safetyd_binary_test.cpp LIBS safetyd_daemon safetyd_config safetyd_opencv)
target_compile_definitions(safetyd_binary_test PRIVATE SAFETYD_BINARY="$<TARGET_FILE:safetyd>"
                           SAFETYCTL_BINARY="$<TARGET_FILE:safetyctl>")
add_dependencies(safetyd_binary_test safetyd safetyctl)

add_test(NAME daemon.unit_security_score
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_unit_security.sh ${SAFETYD_ROOT}/systemd/safetyd.service 1.5)
add_test(NAME daemon.unit_verify
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_unit_verify.sh ${SAFETYD_ROOT}/systemd/safetyd.service
                 $<TARGET_FILE:safetyd>)
set_tests_properties(daemon.unit_security_score daemon.unit_verify PROPERTIES LABELS integration)

add_test(NAME daemon.deb_contents COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_deb.sh ${CMAKE_BINARY_DIR} ${SAFETYD_ROOT})
set_tests_properties(daemon.deb_contents PROPERTIES LABELS integration RUN_SERIAL TRUE)
safetyd_add_gtest(decision_log_replay_test integration SOURCES decision_log_replay_test.cpp LIBS safetyd_daemon safetyd_config)
# The soak's short version (docs/reliability.md): the real daemon for 60 s of simulated time at 160x120, unpaced,
# seeded camera faults and operator resets; with --ci tools/soak.sh asserts replay, missed stops, RSS and a run to
# the end, and reports unexplained faults and output lateness (a shared CI host starves threads; the long soak asserts them).
add_test(NAME daemon.soak_short
         COMMAND bash ${SAFETYD_ROOT}/tools/soak.sh --ci --seconds 60 --seed 7 --size 160x120 --build ${CMAKE_BINARY_DIR}
                 --work ${CMAKE_BINARY_DIR}/soak-short)
# ASan keeps freed memory in quarantine (256 MB by default) to catch use after free, so under the dev preset every
# transient allocation (each incident clip written: +30-36 MB at 160x120, measured) adds to RSS until the quarantine is
# full: the RSS check then measured the quarantine, not a leak (CI, session 8: failed once; locally 1 of 2 runs).
# A 16 MB quarantine still catches recent use after free; LeakSanitizer checks leaks at exit. Ignored by the
# release build.
set_tests_properties(daemon.soak_short PROPERTIES LABELS integration RUN_SERIAL TRUE TIMEOUT 900
                     ENVIRONMENT "ASAN_OPTIONS=quarantine_size_mb=16")
