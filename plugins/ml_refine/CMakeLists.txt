lps_add_plugin(ml_refine SOURCES ml_refine.cc LIBS Ceres::ceres)
