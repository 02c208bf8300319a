
add_subdirectory(micro)
add_subdirectory(e2e)
add_subdirectory(plot)
add_subdirectory(bearings_table)
add_subdirectory(accuracy)
add_subdirectory(calibration)
add_subdirectory(lighthouse)
