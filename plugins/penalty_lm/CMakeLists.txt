lps_add_plugin(penalty_lm SOURCES penalty_lm.cc LIBS Ceres::ceres)
# The shared initial value (wMPS §III-C) lives beside linear_lsq.
target_include_directories(lps_solver_penalty_lm PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../linear_lsq)
