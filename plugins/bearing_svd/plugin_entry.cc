// The plugin's one registration line (the class lives in bearing_svd.cc, which
// is also linked into the bench and the tests through lps_bearing_svd_core).
#include <lps/solver_plugin.h>

#include "bearing_svd.h"

LPS_REGISTER_SOLVER(bearing_svd,
                    "planar (x, y, heading) from receiver azimuths, SVD variants initial/bounded/scaled/weighted "
                    "(Shimshoni 2002)",
                    lps::BearingSvd, .planar_only = true, .min_receivers = 3)
