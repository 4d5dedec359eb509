// SPDX-License-Identifier: GPL-3.0-or-later
// What the binding files share. Each area of the library binds itself in its own file.
#pragma once

#include <pybind11/pybind11.h>

#include "verdant/common/progress.hpp"

namespace verdant::bindings {

// Wraps a Python callable (fraction -> bool or None; False cancels) for native loops that run
// with the GIL released. None gives an empty callback.
ProgressCallback wrap_progress(const pybind11::object& callback);

void bind_registration(pybind11::module_& m);
void bind_surface(pybind11::module_& m);
void bind_layout(pybind11::module_& m);
void bind_cad(pybind11::module_& m);

}  // namespace verdant::bindings
