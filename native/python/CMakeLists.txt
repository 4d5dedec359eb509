# SPDX-License-Identifier: GPL-3.0-or-later
pybind11_add_module(_native MODULE module.cpp registration_bindings.cpp surface_bindings.cpp
  layout_bindings.cpp cad_bindings.cpp)
target_link_libraries(_native PRIVATE verdant::verdant verdant_options)
# The add-on imports the module from its own package folder, in a source checkout as in the
# extension zip.
set_target_properties(_native PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_SOURCE_DIR}/addon/verdant
  LIBRARY_OUTPUT_DIRECTORY_RELEASE ${PROJECT_SOURCE_DIR}/addon/verdant
  LIBRARY_OUTPUT_DIRECTORY_DEBUG ${PROJECT_SOURCE_DIR}/addon/verdant
)
