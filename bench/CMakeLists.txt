
add_subdirectory(micro)
