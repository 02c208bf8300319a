lps_add_plugin(ml_refine SOURCES ml_refine.cc native_backend.cc ceres_backend.cc LIBS Ceres::ceres)
