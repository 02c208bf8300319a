# Helpers of the packaging test scripts (cmake -P).

# lps_run(<out_var> <command>...): runs the command, fails the test with its
# output when it fails, else stores stdout in <out_var>.
function(lps_run out_var)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " cmd "${ARGN}")
    message(FATAL_ERROR "command failed (${rc}): ${cmd}\n--- stdout\n${out}\n--- stderr\n${err}")
  endif()
  set(${out_var} "${out}" PARENT_SCOPE)
endfunction()

# lps_expect_contains(<text> <part> <what>)
function(lps_expect_contains text part what)
  string(FIND "${text}" "${part}" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "${what}: expected to find '${part}' in:\n${text}")
  endif()
endfunction()

function(lps_expect_not_contains text part what)
  string(FIND "${text}" "${part}" at)
  if(NOT at EQUAL -1)
    message(FATAL_ERROR "${what}: did not expect '${part}' in:\n${text}")
  endif()
endfunction()

function(lps_expect_files root)
  foreach(f IN LISTS ARGN)
    if(NOT EXISTS "${root}/${f}")
      message(FATAL_ERROR "missing ${root}/${f}")
    endif()
  endforeach()
endfunction()

# lps_simulate(<bin_dir> <work_dir>): 20 independent revolutions (sigma 2")
# simulated by the installed lps_sim into <work_dir>/timing.csv and truth.csv,
# with the installation's own default configuration.
function(lps_simulate bin work)
  file(MAKE_DIRECTORY ${work})
  lps_run(out ${CMAKE_COMMAND} -E env --unset=LPS_PLUGIN_DIR --unset=LPS_CONFIG
          ${bin}/lps_sim --trajectory random -n 20 --sigma-arcsec 2 --timing ${work}/timing.csv --truth ${work}/truth.csv)
endfunction()

# lps_solve_chain(<bin_dir> <work_dir> <chain> <csv>): solves
# <work_dir>/timing.csv with the installed lps_solve (default configuration and
# plugin directory: the installation's own) into <csv>.
function(lps_solve_chain bin work chain csv)
  lps_run(out ${CMAKE_COMMAND} -E env --unset=LPS_PLUGIN_DIR --unset=LPS_CONFIG
          ${bin}/lps_solve --input ${work}/timing.csv --output ${csv} --truth ${work}/truth.csv
          --solver ${chain} --estimator chain --quiet)
endfunction()

# lps_expect_ok_rows(<csv> <chain> <min_ok>): at least <min_ok> rows OK with
# every stage of <chain> run and successful.
function(lps_expect_ok_rows csv chain min_ok)
  file(STRINGS ${csv} rows REGEX ",OK,${chain},")
  list(LENGTH rows n)
  if(n LESS min_ok)
    file(READ ${csv} text)
    message(FATAL_ERROR "${chain}: ${n} OK rows, expected >= ${min_ok}:\n${text}")
  endif()
  message(STATUS "${chain}: ${n} of 20 revolutions OK")
endfunction()
