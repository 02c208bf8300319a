// A reader for NumPy .npy files holding a 2-D array of floats (the format of
// the motion capture and log exports): format versions 1.0, 2.0 and 3.0,
// dtype '<f8' (or '<f4', converted to double), C order.
#pragma once

#include <string>
#include <vector>

namespace lps::bench {

// Reads the 2-D array in `path` into *data (row-major, rows x cols). Returns
// false with *error naming the file and what is wrong (cannot open, bad
// magic, unsupported version or dtype, Fortran order, a shape that is not
// 2-D, truncated or overlong data); *data, *rows and *cols are then left
// empty / zero.
bool ReadNpy2d(const std::string& path, std::vector<double>* data, int* rows, int* cols, std::string* error);

}  // namespace lps::bench
