// The second calibration layout: 12 receivers on the walls of an
// 8 m x 6 m x 2.5 m room, facing the volume, all with a default survey
// entry. Used by lps_calib_bench and by tests/survey_monitor_test.cpp.
#pragma once

#include <lps/config.h>

namespace lps::bench {

inline void SetRoomLayout(Config* c) {
  LandmarkMap m;
  const double pts[12][3] = {{7.8, 0.8, 1.2}, {7.8, 2.4, 2.2}, {7.8, 3.9, 0.9}, {7.8, 5.3, 1.9},
                             {6.0, 5.9, 1.4}, {4.2, 5.9, 2.3}, {2.0, 5.9, 1.0}, {0.2, 4.6, 2.0},
                             {0.2, 1.6, 1.3}, {2.2, 0.1, 2.2}, {4.4, 0.1, 1.1}, {6.2, 0.1, 2.0}};
  for (int i = 0; i < 12; ++i) m.Add({i + 1, Vec3(pts[i][0], pts[i][1], pts[i][2])});
  c->landmarks = m;
  c->landmark_survey.clear();
  for (int i = 1; i <= 12; ++i) c->landmark_survey[i] = LandmarkSurvey();
}

}  // namespace lps::bench
