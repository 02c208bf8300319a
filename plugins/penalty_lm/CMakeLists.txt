lps_add_plugin(penalty_lm SOURCES penalty_lm.cc LIBS Ceres::ceres)
