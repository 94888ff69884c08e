# Hardware-in-the-loop tests (label hil): a Debian kernel booted under QEMU/TCG with vcan and gpio-sim.
# See docs/hil.md. The boot is a FIXTURES_SETUP test; every guest check is its own ctest test that reads the
# boot's serial log (kept in this build folder as the artefact).

# The guest programs are static and run without the host's sanitizer runtimes: drop the sanitizer flags that the
# dev preset adds for the whole tree (directory properties, so this only affects tests/hil).
set_property(DIRECTORY PROPERTY COMPILE_OPTIONS "")
set_property(DIRECTORY PROPERTY LINK_OPTIONS "")

find_library(SAFETYD_GPIOD_STATIC NAMES libgpiod.a)
if(NOT SAFETYD_GPIOD_STATIC)
  message(FATAL_ERROR "libgpiod.a not found (Debian package libgpiod-dev, see tools/install-deps.sh)")
endif()

add_executable(hil_probe guest/hil_probe.cpp)
target_link_libraries(hil_probe PRIVATE safetyd_warnings ${SAFETYD_GPIOD_STATIC})
target_link_options(hil_probe PRIVATE -static)

# Programs under test in the guest. The dev preset builds with ASan/UBSan, whose runtimes need system calls that the
# hardened unit forbids (setrlimit is in @resources, LeakSanitizer's ptrace in @debug), so a sanitized safetyd
# cannot run under systemd/safetyd.service. The guest therefore gets an unsanitized RelWithDebInfo build of the
# same sources, made in a sub-build of this tree; a build that is unsanitized already is used as it is. The
# sub-build does not repeat -Werror: the main build is the warnings gate, and g++ 12 at -O2 reports
# -Wnull-dereference false positives that -O1 does not.
#   safetyd_hil_guest_program(VAR TARGET): VAR = path of TARGET's guest build ("" if TARGET does not exist).
set(_hil_guest_targets "")
foreach(_t safetyd safety-armsim safetyctl safety-eval)
  if(TARGET ${_t})
    list(APPEND _hil_guest_targets ${_t})
  endif()
endforeach()
set(_hil_guest_dir ${CMAKE_CURRENT_BINARY_DIR}/guest-build)
if(SAFETYD_SANITIZE AND _hil_guest_targets)
  include(ExternalProject)
  string(REPLACE ";" " " _hil_targets_str "${_hil_guest_targets}")
  ExternalProject_Add(hil_guest_build
    SOURCE_DIR ${SAFETYD_ROOT}
    BINARY_DIR ${_hil_guest_dir}
    CMAKE_ARGS -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -g -DNDEBUG"
               -DSAFETYD_SANITIZE= -DSAFETYD_WERROR=OFF -DBUILD_TESTING=OFF
               -DSAFETYD_BUILD_BENCH=OFF -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
    BUILD_COMMAND ${CMAKE_COMMAND} --build <BINARY_DIR> -j 2 --target ${_hil_guest_targets}
    INSTALL_COMMAND ""
    # The sub-build's own dependency tracking decides what to recompile.
    BUILD_ALWAYS TRUE)
endif()
function(safetyd_hil_guest_program var target)
  if(NOT TARGET ${target})
    set(${var} "" PARENT_SCOPE)
  elseif(SAFETYD_SANITIZE)
    get_target_property(_bindir ${target} BINARY_DIR)
    file(RELATIVE_PATH _rel ${CMAKE_BINARY_DIR} ${_bindir})
    get_target_property(_name ${target} OUTPUT_NAME)
    if(NOT _name)
      set(_name ${target})
    endif()
    set(${var} ${_hil_guest_dir}/${_rel}/${_name} PARENT_SCOPE)
  else()
    set(${var} $<TARGET_FILE:${target}> PARENT_SCOPE)
  endif()
endfunction()

# safetyd_hil_checks(IMAGE CHECKS_FILE BOOT_COMMAND...): one setup test hil.IMAGE.boot that boots and writes
# <out>/serial.log, and one test hil.IMAGE.<check> per check named in CHECKS_FILE. "@OUT@" in BOOT_COMMAND
# stands for the image's output folder in this build tree.
function(safetyd_hil_checks image checks_file)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/${image})
  set(cmd ${ARGN})
  list(TRANSFORM cmd REPLACE "@OUT@" "${out}")
  add_test(NAME hil.${image}.boot COMMAND ${cmd})
  # From scratch this downloads ~230 MB of kernel packages and builds gpio-sim; cached runs only boot.
  set_tests_properties(hil.${image}.boot PROPERTIES LABELS hil TIMEOUT 1500 FIXTURES_SETUP hil_${image}
                       RUN_SERIAL TRUE)
  file(STRINGS ${checks_file} _lines REGEX "^[A-Za-z0-9_]+[ \t]")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${checks_file})
  foreach(_l ${_lines})
    string(REGEX MATCH "^[A-Za-z0-9_]+" _name "${_l}")
    add_test(NAME hil.${image}.${_name}
             COMMAND grep -q -E "^CHECK ${_name}: PASS( |$)" ${out}/serial.log)
    set_tests_properties(hil.${image}.${_name} PROPERTIES LABELS hil FIXTURES_REQUIRED hil_${image} TIMEOUT 30)
  endforeach()
endfunction()

safetyd_hil_checks(busybox ${CMAKE_CURRENT_SOURCE_DIR}/checks/busybox.checks
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/run-busybox.sh $<TARGET_FILE:hil_probe> @OUT@)

# The systemd-as-PID-1 guest (debootstrap minbase bookworm root, cached).
safetyd_hil_checks(systemd ${CMAKE_CURRENT_SOURCE_DIR}/checks/systemd.checks
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/run-systemd.sh @OUT@ ${CMAKE_CURRENT_SOURCE_DIR}/checks/systemd.checks
                   --bin $<TARGET_FILE:hil_probe>:/usr/bin/hil_probe)

# safetyd under the real unit (systemd/safetyd.service, sysusers, tmpfiles) in the systemd guest.
safetyd_hil_guest_program(_hil_safetyd safetyd)
safetyd_hil_guest_program(_hil_armsim safety-armsim)
safetyd_hil_guest_program(_hil_safetyctl safetyctl)
# safety-eval records the commissioning reference (the empty workspace) for the scenario replays with someone
# present from the start, as an installer does (docs/performance.md, "Commissioning reference in the daemon").
# (Without it those rows fail in the guest: "safety-eval: not found".)
safetyd_hil_guest_program(_hil_eval safety-eval)
set(_hil_eval_arg "")
if(_hil_eval)
  set(_hil_eval_arg --bin ${_hil_eval}:/usr/bin/safety-eval)
endif()
if(_hil_safetyd AND _hil_armsim AND _hil_safetyctl)
  set(_g ${CMAKE_CURRENT_SOURCE_DIR}/guest/etc)
  # The scenario replays (hil.daemon.scenario_*) replay these files exactly as the repository has them; hil-scene
  # rewrites only their timing and the guest's lens in the guest (docs/hil.md, "Scenario replays").
  file(GLOB _hil_scenarios CONFIGURE_DEPENDS ${SAFETYD_ROOT}/config/scenarios/*.toml)
  set(_hil_scenario_args "")
  foreach(_s ${_hil_scenarios})
    get_filename_component(_sn ${_s} NAME)
    list(APPEND _hil_scenario_args --file ${_s}:/usr/share/hil/scenarios/${_sn})
  endforeach()
  safetyd_hil_checks(daemon ${CMAKE_CURRENT_SOURCE_DIR}/checks/daemon.checks
                     bash ${CMAKE_CURRENT_SOURCE_DIR}/run-systemd.sh @OUT@ ${CMAKE_CURRENT_SOURCE_DIR}/checks/daemon.checks
                     # OpenCV's Debian build brings ~250 shared libraries (~300 MB) into the RAM root.
                     --mem 2048
                     # Two emulated CPUs (two host threads under multi-threaded TCG): the daemon's render, pipeline
                     # and output threads and safety-armsim run beside each other, as on the robot's multi-core CPU.
                     --smp 2
                     --bin $<TARGET_FILE:hil_probe>:/usr/bin/hil_probe
                     --bin ${_hil_safetyd}:/usr/bin/safetyd
                     --bin ${_hil_armsim}:/usr/bin/safety-armsim
                     --bin ${_hil_safetyctl}:/usr/bin/safetyctl
                     ${_hil_eval_arg}
                     --file ${SAFETYD_ROOT}/systemd/safetyd.service:/usr/lib/systemd/system/safetyd.service
                     --file ${SAFETYD_ROOT}/systemd/safetyd.sysusers:/usr/lib/sysusers.d/safetyd.conf
                     --file ${SAFETYD_ROOT}/systemd/safetyd.tmpfiles:/usr/lib/tmpfiles.d/safetyd.conf
                     --file ${_g}/safetyd-hil.toml:/etc/safetyd/robot.toml
                     # Pristine copy: the rows of hil-gpio.sh start from it (earlier rows edit robot.toml).
                     --file ${_g}/safetyd-hil.toml:/usr/share/hil/safetyd-hil.toml
                     --file ${_g}/hil_walk_in_stop.toml:/etc/safetyd/hil_walk_in_stop.toml
                     ${_hil_scenario_args})
  # The fault matrix shares one boot: about 25-30 min of guest time on this loaded 2-core host (docs/hil.md: the rows
  # before the fault matrix about 300 s, the registered fault and GPIO rows 1330-1485 s with their retries). Twice
  # that (rounded up) for a slower CI host: 3600 s for QEMU; ctest's limit adds a fresh machine's image build (~5 min).
  # The scenario replays add about 620-650 s (session 6, sum of their row times): twice that, 1300 s more on both.
  set_tests_properties(hil.daemon.boot PROPERTIES TIMEOUT 5300 ENVIRONMENT SAFETYD_HIL_BOOT_TIMEOUT=4900)
endif()

# The judge itself: a failing check, a forged RESULT line followed by a kernel crash, and a hung guest must each
# fail the run, for the right reason.
set(_selftest ${CMAKE_CURRENT_BINARY_DIR}/selftest)
function(safetyd_hil_selftest name verdict regex checks)
  add_test(NAME hil.harness.${name}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/expect-failure.sh ${_selftest}/${name} ${verdict} ${regex} --
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/run-busybox.sh $<TARGET_FILE:hil_probe> ${_selftest}/${name}
                   ${CMAKE_CURRENT_SOURCE_DIR}/checks/${checks})
  set_tests_properties(hil.harness.${name} PROPERTIES LABELS hil TIMEOUT 1500 RUN_SERIAL TRUE ${ARGN})
endfunction()
safetyd_hil_selftest(failing_check_fails_run guest-fail "^CHECK must_fail: FAIL" selftest-fail.checks)
safetyd_hil_selftest(forged_result_without_exit_port_fails_run no-exit-port "^RESULT: PASS$" selftest-crash.checks)
# 40 s is ample for this boot (3-10 s) and bounds what the test costs.
safetyd_hil_selftest(hung_guest_times_out timeout "hanging on purpose" selftest-hang.checks
                     ENVIRONMENT SAFETYD_HIL_BOOT_TIMEOUT=40)
