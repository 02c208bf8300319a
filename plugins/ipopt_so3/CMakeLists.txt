# Ipopt (coinor-libipopt-dev, installed by scripts/setup.sh) through pkg-config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
lps_add_plugin(ipopt_so3 SOURCES ipopt_so3.cc LIBS PkgConfig::IPOPT)
