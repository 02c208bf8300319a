# One directory per solver plugin; each is self-contained (lps_add_plugin).
set(LPS_PLUGINS
  closed_form_3pt
  linear_lsq
  penalty_lm
  ipopt_so3
  ml_refine
  bearing_svd
)
foreach(p IN LISTS LPS_PLUGINS)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${p}/CMakeLists.txt)
    add_subdirectory(${p})
  endif()
endforeach()
