lps_add_plugin(closed_form_3pt SOURCES closed_form_3pt.cc p3p.cc)
