lps_add_tool(lps_sim SOURCES lps_sim.cc LIBS CLI11::CLI11)
lps_add_tool(lps_solve SOURCES lps_solve.cc solve_bodies.cc LIBS CLI11::CLI11)
lps_add_tool(lps_calibrate SOURCES lps_calibrate.cc calibrate_stations.cc LIBS CLI11::CLI11 lps_calibration)
