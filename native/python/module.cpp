// SPDX-License-Identifier: GPL-3.0-or-later
// verdant._native: bindings only. No logic lives here beyond converting between numpy/Python
// and the C++ types; the Python package builds its API on top.
#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <memory>
#include <optional>
#include <string>

#include "bindings.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/common/memory.hpp"
#include "verdant/common/parallel.hpp"
#include "verdant/common/point_cloud.hpp"
#include "verdant/io/cloud_io.hpp"
#include "verdant/io/crs.hpp"
#include "verdant/io/image.hpp"
#include "verdant/io/mkv.hpp"
#include "verdant/io/rgbd.hpp"
#include "verdant/preprocess/filters.hpp"
#include "verdant/preprocess/ground_filter.hpp"
#include "verdant/preprocess/normals.hpp"
#include "verdant/preprocess/voxel_grid.hpp"

namespace py = pybind11;
using namespace verdant;

static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "points must be packed xyz");
static_assert(sizeof(Rgb8) == 3, "colours must be packed rgb");

namespace {

// A numpy array that aliases `data` and keeps `owner` alive: no copy for millions of points.
template <typename T>
py::array_t<T> view(T* data, std::size_t rows, std::size_t cols, py::handle owner) {
  if (rows == 0) return py::array_t<T>(std::vector<py::ssize_t>{0, static_cast<py::ssize_t>(cols)});
  return py::array_t<T>(
      {static_cast<py::ssize_t>(rows), static_cast<py::ssize_t>(cols)},
      {static_cast<py::ssize_t>(cols * sizeof(T)), static_cast<py::ssize_t>(sizeof(T))}, data,
      owner);
}

template <typename T, typename A>
py::array_t<T> view1(std::vector<T, A>& values, py::handle owner) {
  if (values.empty()) return py::array_t<T>(0);
  return py::array_t<T>({static_cast<py::ssize_t>(values.size())},
                        {static_cast<py::ssize_t>(sizeof(T))}, values.data(), owner);
}

// Replaces one per-point attribute from a 1-D array (None clears it).
template <typename T, typename A>
void set_values(std::vector<T, A>& values, const PointCloud& cloud, py::handle array,
                const char* what) {
  if (array.is_none()) {
    values.clear();
    return;
  }
  auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(array);
  if (!a || a.ndim() != 1) throw std::invalid_argument(std::string(what) + " must be a 1-D array");
  if (static_cast<std::size_t>(a.shape(0)) != cloud.size()) {
    throw std::invalid_argument(std::string(what) + " has " + std::to_string(a.shape(0)) +
                                " values for " + std::to_string(cloud.size()) + " points");
  }
  values.assign(a.data(), a.data() + a.shape(0));
}

template <typename T>
py::array_t<T, py::array::c_style | py::array::forcecast> as_rows(py::handle array,
                                                                  const char* what) {
  auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(array);
  if (!a) throw std::invalid_argument(std::string(what) + " must be an array of numbers");
  if (a.ndim() != 2 || a.shape(1) != 3) {
    throw std::invalid_argument(std::string(what) + " must have shape (N, 3), got " +
                                std::string(py::str(py::getattr(array, "shape", py::none()))));
  }
  return a;
}

void set_points(PointCloud& cloud, py::handle array) {
  const auto a = as_rows<float>(array, "points");
  const auto n = static_cast<std::size_t>(a.shape(0));
  cloud.points.resize(n);
  std::memcpy(static_cast<void*>(cloud.points.data()), a.data(), n * sizeof(Eigen::Vector3f));
}

void set_normals(PointCloud& cloud, py::handle array) {
  if (array.is_none()) {
    cloud.normals.clear();
    return;
  }
  const auto a = as_rows<float>(array, "normals");
  const auto n = static_cast<std::size_t>(a.shape(0));
  if (n != cloud.size()) {
    throw std::invalid_argument("normals has " + std::to_string(n) + " rows for " +
                                std::to_string(cloud.size()) + " points");
  }
  cloud.normals.resize(n);
  std::memcpy(static_cast<void*>(cloud.normals.data()), a.data(), n * sizeof(Eigen::Vector3f));
}

void set_colors(PointCloud& cloud, py::handle array) {
  if (array.is_none()) {
    cloud.colors.clear();
    return;
  }
  const auto a = as_rows<std::uint8_t>(array, "colors");
  const auto n = static_cast<std::size_t>(a.shape(0));
  if (n != cloud.size()) {
    throw std::invalid_argument("colors has " + std::to_string(n) + " rows for " +
                                std::to_string(cloud.size()) + " points");
  }
  cloud.colors.resize(n);
  std::memcpy(cloud.colors.data(), a.data(), n * sizeof(Rgb8));
}

py::object crs_dict(const io::CrsInfo& crs) {
  if (!crs.known() && crs.horizontal_unit == "unknown") return py::none();
  py::dict d;
  d["definition"] = crs.definition.empty() ? py::object(py::none()) : py::str(crs.definition);
  d["name"] = crs.name;
  d["epsg"] = crs.epsg == 0 ? py::object(py::none()) : py::int_(crs.epsg);
  d["source"] = crs.source;
  d["horizontal_unit"] = crs.horizontal_unit;
  d["horizontal_to_metres"] = crs.horizontal_to_metres;
  d["vertical_unit"] = crs.vertical_unit;
  d["vertical_to_metres"] = crs.vertical_to_metres;
  d["geographic"] = crs.geographic;
  return d;
}

py::dict report_dict(const io::ReadReport& r) {
  py::dict d;
  d["format"] = r.format;
  d["encoding"] = r.encoding;
  d["points_in_file"] = r.points_in_file;
  d["dropped_non_finite"] = r.dropped_non_finite;
  d["cleared_normals"] = r.cleared_normals;
  d["width"] = r.width;
  d["height"] = r.height;
  d["ignored"] = r.ignored;
  d["warnings"] = r.warnings;
  if (!r.version.empty()) d["version"] = r.version;
  if (r.point_format >= 0) d["point_format"] = r.point_format;
  if (r.header_bounds) {
    py::dict b;
    b["min"] = std::vector<double>(r.header_bounds->min.data(), r.header_bounds->min.data() + 3);
    b["max"] = std::vector<double>(r.header_bounds->max.data(), r.header_bounds->max.data() + 3);
    d["header_bounds"] = b;
    d["header_points"] = r.header_points;
  }
  d["crs"] = crs_dict(r.crs);
  d["read_ms"] = r.read_ms;
  return d;
}

io::CloudFormat format_from_string(const std::string& name) {
  if (name == "auto") return io::CloudFormat::kAuto;
  if (name == "ply") return io::CloudFormat::kPly;
  if (name == "pcd") return io::CloudFormat::kPcd;
  if (name == "las") return io::CloudFormat::kLas;
  if (name == "text") return io::CloudFormat::kText;
  throw std::invalid_argument("unknown cloud format '" + name +
                              "'; use auto, ply, pcd, las or text");
}

std::string format_to_string(io::CloudFormat format) {
  switch (format) {
    case io::CloudFormat::kAuto:
      return "auto";
    case io::CloudFormat::kPly:
      return "ply";
    case io::CloudFormat::kPcd:
      return "pcd";
    case io::CloudFormat::kLas:
      return "las";
    case io::CloudFormat::kText:
      return "text";
  }
  return "auto";
}

// An image as a numpy array (a copy: images are small beside clouds): uint8 or uint16,
// (height, width) or (height, width, channels).
py::array image_array(const io::Image& image) {
  std::vector<py::ssize_t> shape{image.height, image.width};
  if (image.channels > 1) shape.push_back(image.channels);
  if (image.bits == 16) return py::array(py::array_t<std::uint16_t>(shape, image.data16.data()));
  return py::array(py::array_t<std::uint8_t>(shape, image.data8.data()));
}

py::dict frame_report(const io::RgbdFrameResult& r) {
  py::dict d;
  d["pixels"] = r.pixels;
  d["valid"] = r.valid;
  d["no_depth"] = r.no_depth;
  d["out_of_range"] = r.out_of_range;
  d["edge_rejected"] = r.edge_rejected;
  d["uncoloured"] = r.uncoloured;
  return d;
}

py::dict track_dict(const io::MkvTrack& t) {
  py::dict d;
  d["name"] = t.name;
  d["codec"] = t.codec;
  d["width"] = t.width;
  d["height"] = t.height;
  return d;
}

py::dict mkv_frame_dict(const io::MkvFrame& f) {
  py::dict d;
  d["index"] = f.index;
  d["timestamp_us"] = f.timestamp_us;
  d["color_timestamp_us"] = f.color ? py::object(py::int_(f.color_timestamp_us)) : py::none();
  d["depth_size"] = py::make_tuple(f.depth.width, f.depth.height);
  d["color_size"] = f.color ? py::object(py::make_tuple(f.color->width, f.color->height))
                            : py::object(py::none());
  return d;
}

}  // namespace

namespace verdant::bindings {

// Wraps a Python callable so native loops can call it with the GIL released around them. The
// callable sits behind a shared_ptr whose deleter takes the GIL, so the std::function may be
// copied and destroyed on any thread without touching Python reference counts.
ProgressCallback wrap_progress(const py::object& callback) {
  if (callback.is_none()) return {};
  std::shared_ptr<py::object> held(new py::object(callback), [](py::object* o) {
    py::gil_scoped_acquire gil;
    delete o;
  });
  return [held](double fraction) {
    py::gil_scoped_acquire gil;
    const py::object result = (*held)(fraction);
    return result.is_none() || result.cast<bool>();
  };
}

}  // namespace verdant::bindings

using verdant::bindings::wrap_progress;

PYBIND11_MODULE(_native, m) {
  m.doc() = "Verdant's native library (C++): point clouds and their readers and writers.";
  m.attr("__version__") = VERDANT_VERSION;

  // Project errors. FormatError is also a ValueError and IoError an OSError, so callers that
  // catch the standard types keep working.
  auto base = py::register_exception<Error>(m, "VerdantError", PyExc_RuntimeError);
  static py::object format_error = py::reinterpret_steal<py::object>(PyErr_NewExceptionWithDoc(
      "verdant._native.FormatError", "A file's content does not follow its format.",
      py::make_tuple(base, py::handle(PyExc_ValueError)).ptr(), nullptr));
  static py::object io_error = py::reinterpret_steal<py::object>(PyErr_NewExceptionWithDoc(
      "verdant._native.IoError", "The file system refused a read or write.",
      py::make_tuple(base, py::handle(PyExc_OSError)).ptr(), nullptr));
  static py::object cancelled = py::reinterpret_steal<py::object>(PyErr_NewExceptionWithDoc(
      "verdant._native.Cancelled", "The progress callback asked the work to stop.",
      py::make_tuple(base).ptr(), nullptr));
  m.attr("FormatError") = format_error;
  m.attr("IoError") = io_error;
  m.attr("Cancelled") = cancelled;
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const FormatError& e) {
      PyErr_SetString(format_error.ptr(), e.what());
    } catch (const IoError& e) {
      PyErr_SetString(io_error.ptr(), e.what());
    } catch (const Cancelled& e) {
      PyErr_SetString(cancelled.ptr(), e.what());
    }
  });

  py::class_<PointCloud>(m, "PointCloud",
                         "Points as float32 relative to a float64 origin (absolute = origin + "
                         "point), with optional normals and 8-bit colours.")
      .def(py::init<>())
      .def(py::init([](py::handle points, py::handle normals, py::handle colors,
                       const Eigen::Vector3d& origin) {
             PointCloud cloud;
             cloud.origin = origin;
             set_points(cloud, points);
             set_normals(cloud, normals);
             set_colors(cloud, colors);
             cloud.check_consistent();
             return cloud;
           }),
           py::arg("points"), py::arg("normals") = py::none(), py::arg("colors") = py::none(),
           py::arg("origin") = Eigen::Vector3d::Zero())
      .def("__len__", &PointCloud::size)
      .def_property_readonly("size", &PointCloud::size)
      .def_property(
          "origin", [](const PointCloud& c) { return c.origin; },
          [](PointCloud& c, const Eigen::Vector3d& o) {
            if (!o.allFinite()) throw std::invalid_argument("origin must be finite");
            c.origin = o;
          },
          "float64 offset added to every point")
      .def_property(
          "points",
          [](py::object self) {
            auto& c = self.cast<PointCloud&>();
            return view(c.points.empty() ? nullptr : c.points.data()->data(), c.size(), 3, self);
          },
          [](PointCloud& c, py::handle a) {
            const auto rows = as_rows<float>(a, "points");
            bool attributes = false;
            c.for_each_attribute([&](const char*, const auto& v) { attributes |= !v.empty(); });
            if (attributes && static_cast<std::size_t>(rows.shape(0)) != c.size()) {
              throw std::invalid_argument(
                  "new points would not match the cloud's other fields (normals, colours, ...); "
                  "set those to None first, or make a new PointCloud");
            }
            set_points(c, rows);
          },
          "(N, 3) float32 view of the points relative to origin (no copy)")
      .def_property(
          "normals",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (!c.has_normals()) return py::none();
            return view(c.normals.data()->data(), c.size(), 3, self);
          },
          [](PointCloud& c, py::handle a) { set_normals(c, a); },
          "(N, 3) float32 view of the normals, or None")
      .def_property(
          "colors",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (!c.has_colors()) return py::none();
            return view(&c.colors.data()->r, c.size(), 3, self);
          },
          [](PointCloud& c, py::handle a) { set_colors(c, a); },
          "(N, 3) uint8 view of the colours, or None")
      .def_property(
          "intensity",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (!c.has_intensity()) return py::none();
            return view1(c.intensity, self);
          },
          [](PointCloud& c, py::handle a) { set_values(c.intensity, c, a, "intensity"); },
          "(N,) uint16 view of the intensities, or None")
      .def_property(
          "classification",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (!c.has_classification()) return py::none();
            return view1(c.classification, self);
          },
          [](PointCloud& c, py::handle a) { set_values(c.classification, c, a, "classification"); },
          "(N,) uint8 view of the ASPRS classes (2 = ground), or None")
      .def_property(
          "return_number",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (c.return_number.empty()) return py::none();
            return view1(c.return_number, self);
          },
          [](PointCloud& c, py::handle a) { set_values(c.return_number, c, a, "return_number"); })
      .def_property(
          "number_of_returns",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (c.number_of_returns.empty()) return py::none();
            return view1(c.number_of_returns, self);
          },
          [](PointCloud& c, py::handle a) {
            set_values(c.number_of_returns, c, a, "number_of_returns");
          })
      .def_property_readonly(
          "scalar_fields",
          [](py::object self) {
            auto& c = self.cast<PointCloud&>();
            py::dict fields;
            for (auto& field : c.scalar_fields)
              fields[py::str(field.name)] = view1(field.values, self);
            return fields;
          },
          "dict of name -> (N,) float64 view of each extra per-point field")
      .def(
          "set_scalar_field",
          [](PointCloud& c, const std::string& name, py::handle a) {
            for (auto it = c.scalar_fields.begin(); it != c.scalar_fields.end(); ++it) {
              if (it->name == name) {
                if (a.is_none()) {
                  c.scalar_fields.erase(it);
                  return;
                }
                set_values(it->values, c, a, name.c_str());
                return;
              }
            }
            if (a.is_none()) return;
            Buffer<double> values;
            set_values(values, c, a, name.c_str());
            c.add_scalar_field(name).values = std::move(values);
          },
          py::arg("name"), py::arg("values"), "Add or replace a scalar field; None removes it.")
      .def_property(
          "sensor_pose",
          [](const PointCloud& c) -> py::object {
            if (!c.sensor_pose) return py::none();
            return py::cast(*c.sensor_pose);
          },
          [](PointCloud& c, py::handle a) {
            if (a.is_none()) {
              c.sensor_pose.reset();
              return;
            }
            const auto pose = a.cast<Eigen::Matrix4d>();
            if (!pose.allFinite()) throw std::invalid_argument("sensor pose must be finite");
            c.sensor_pose = pose;
          },
          "4x4 T_cloud_sensor in absolute coordinates, or None")
      .def_property_readonly("has_normals", &PointCloud::has_normals)
      .def_property_readonly("has_colors", &PointCloud::has_colors)
      .def(
          "bounds",
          [](const PointCloud& c) {
            const Bounds b = c.bounds();
            return py::make_tuple(b.min, b.max);
          },
          "(min, max) corners in absolute float64 coordinates")
      .def("__repr__", [](const PointCloud& c) {
        std::string fields;
        c.for_each_attribute([&](const char* name, const auto& v) {
          if (!v.empty()) fields += std::string(", ") + name;
        });
        return "<verdant PointCloud " + std::to_string(c.size()) + " points" + fields + ">";
      });

  m.def(
      "keep_work_on_this_thread", [](bool keep) { keep_work_on_this_thread(keep); },
      py::arg("keep"),
      "While set, native work called from this thread runs on it alone, and parallel work "
      "called from other threads on their own threads: for callers that run other work on the "
      "other cores at the same time. The results are the same to the bit.");
  m.def(
      "remove_non_finite",
      [](PointCloud& cloud) {
        const auto r = remove_non_finite(cloud);
        py::dict d;
        d["removed_points"] = r.removed_points;
        d["cleared_normals"] = r.cleared_normals;
        return d;
      },
      py::arg("cloud"), "Drop points with NaN/inf coordinates in place; returns the counts.");

  m.def(
      "scale_coordinates",
      [](PointCloud& cloud, const Eigen::Vector3d& factors) { scale_coordinates(cloud, factors); },
      py::arg("cloud"), py::arg("factors"),
      "Multiply coordinates per axis in place (a unit conversion); normals stay unit length.");
  m.def(
      "transform_cloud",
      [](PointCloud& cloud, const Eigen::Matrix4d& T) {
        py::gil_scoped_release release;
        transform_cloud(cloud, T);
      },
      py::arg("cloud"), py::arg("T"),
      "Move the cloud by a rigid 4x4 transform (absolute coordinates) in place, in float64.");
  m.def(
      "merge_clouds",
      [](const std::vector<const PointCloud*>& clouds) {
        std::vector<std::string> dropped;
        PointCloud merged;
        {
          py::gil_scoped_release release;
          merged = merge_clouds(clouds, &dropped);
        }
        return py::make_tuple(std::move(merged), dropped);
      },
      py::arg("clouds"),
      "One cloud of all the points, relative to the first origin; returns (cloud, names of "
      "attributes dropped because some input lacked them).");
  m.def(
      "describe_crs",
      [](const std::string& definition) {
        io::CrsInfo crs;
        crs.definition = definition;
        io::describe_crs(crs);
        return crs_dict(crs);
      },
      py::arg("definition"), "Name, EPSG code and units of a CRS (EPSG:N or WKT), through PROJ.");
  m.def(
      "reproject",
      [](PointCloud& cloud, const std::string& source, const std::string& target) {
        io::ReprojectResult r;
        {
          py::gil_scoped_release release;
          r = io::reproject(cloud, source, target);
        }
        py::dict d;
        d["source"] = r.source;
        d["target"] = r.target;
        d["target_unit"] = r.target_unit;
        d["target_to_metres"] = r.target_to_metres;
        return d;
      },
      py::arg("cloud"), py::arg("source"), py::arg("target"),
      "Reproject in place from one CRS to another through PROJ (float64 throughout).");

  py::class_<io::ReadOptions>(m, "ReadOptions")
      .def(py::init<>())
      .def_readwrite("drop_non_finite", &io::ReadOptions::drop_non_finite)
      .def_readwrite("columns", &io::ReadOptions::columns)
      .def_property(
          "delimiter",
          [](const io::ReadOptions& o) {
            return o.delimiter == '\0' ? std::string("auto") : std::string(1, o.delimiter);
          },
          [](io::ReadOptions& o, const std::string& d) {
            if (d == "auto") {
              o.delimiter = '\0';
            } else if (d.size() == 1 && std::string(",; \t").find(d[0]) != std::string::npos) {
              o.delimiter = d[0] == '\t' ? ' ' : d[0];
            } else {
              throw std::invalid_argument("delimiter must be auto, ',', ';', ' ' or a tab");
            }
          })
      .def_property(
          "format", [](const io::ReadOptions& o) { return format_to_string(o.format); },
          [](io::ReadOptions& o, const std::string& s) { o.format = format_from_string(s); })
      .def_property(
          "progress", [](const io::ReadOptions&) { return py::none(); },
          [](io::ReadOptions& o, const py::object& cb) { o.progress = wrap_progress(cb); },
          "callable(fraction) -> bool|None; False cancels");

  py::class_<io::PlyWriteOptions>(m, "PlyWriteOptions")
      .def(py::init<>())
      .def_property(
          "encoding", [](const io::PlyWriteOptions& o) { return io::to_string(o.encoding); },
          [](io::PlyWriteOptions& o, const std::string& s) {
            o.encoding = io::ply_encoding_from_string(s);
          })
      .def_readwrite("write_normals", &io::PlyWriteOptions::write_normals)
      .def_readwrite("write_colors", &io::PlyWriteOptions::write_colors)
      .def_readwrite("comment", &io::PlyWriteOptions::comment);

  m.def(
      "read_cloud",
      [](const std::string& path, const io::ReadOptions& options) {
        io::ReadResult result;
        {
          py::gil_scoped_release release;
          result = io::read_cloud(path, options);
        }
        return py::make_tuple(std::move(result.cloud), report_dict(result.report));
      },
      py::arg("path"), py::arg("options") = io::ReadOptions(),
      "Read a PLY or PCD file; returns (PointCloud, report dict).");

  py::class_<preprocess::VoxelGridOptions>(m, "VoxelGridOptions")
      .def(py::init<>())
      .def_readwrite("voxel_size_m", &preprocess::VoxelGridOptions::voxel_size_m)
      .def_readwrite("min_points_per_voxel", &preprocess::VoxelGridOptions::min_points_per_voxel);

  m.def(
      "voxel_grid",
      [](const PointCloud& cloud, const preprocess::VoxelGridOptions& options,
         const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        preprocess::VoxelGridResult r;
        {
          py::gil_scoped_release release;
          r = preprocess::voxel_grid(cloud, options, callback);
        }
        py::dict d;
        d["input_points"] = r.input_points;
        d["voxels"] = r.voxels;
        d["dropped_voxels"] = r.dropped_voxels;
        d["elapsed_ms"] = r.elapsed_ms;
        return py::make_tuple(std::move(r.cloud), d);
      },
      py::arg("cloud"), py::arg("options") = preprocess::VoxelGridOptions(),
      py::arg("progress") = py::none(),
      "Voxel-grid downsampling: one centroid per occupied voxel; returns (cloud, report).");

  py::enum_<preprocess::NormalOrientation>(m, "NormalOrientation")
      .value("auto", preprocess::NormalOrientation::kAuto)
      .value("none", preprocess::NormalOrientation::kNone)
      .value("sensor", preprocess::NormalOrientation::kTowardSensor)
      .value("up", preprocess::NormalOrientation::kUp)
      .value("propagate", preprocess::NormalOrientation::kPropagate);
  py::enum_<preprocess::PcaCentre>(m, "PcaCentre")
      .value("centroid", preprocess::PcaCentre::kCentroid)
      .value("query_point", preprocess::PcaCentre::kQueryPoint);
  py::class_<preprocess::NormalOptions>(m, "NormalOptions")
      .def(py::init<>())
      .def_readwrite("k_neighbours", &preprocess::NormalOptions::k_neighbours)
      .def_readwrite("max_radius_m", &preprocess::NormalOptions::max_radius_m)
      .def_readwrite("orientation", &preprocess::NormalOptions::orientation)
      .def_readwrite("up", &preprocess::NormalOptions::up)
      .def_readwrite("centre", &preprocess::NormalOptions::centre)
      .def_readwrite("store_curvature", &preprocess::NormalOptions::store_curvature);
  m.def(
      "estimate_normals",
      [](PointCloud& cloud, const preprocess::NormalOptions& options, const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        preprocess::NormalResult r;
        {
          py::gil_scoped_release release;
          r = preprocess::estimate_normals(cloud, options, callback);
        }
        py::dict d;
        d["estimated"] = r.estimated;
        d["degenerate"] = r.degenerate;
        d["flipped"] = r.flipped;
        d["orientation"] = r.orientation;
        d["components"] = r.components;
        d["elapsed_ms"] = r.elapsed_ms;
        return d;
      },
      py::arg("cloud"), py::arg("options") = preprocess::NormalOptions(),
      py::arg("progress") = py::none(), "PCA normals (paper Eq. 7), in place; returns a report.");

  py::class_<preprocess::GroundFilterOptions>(m, "GroundFilterOptions")
      .def(py::init<>())
      .def_readwrite("cell_m", &preprocess::GroundFilterOptions::cell_m)
      .def_readwrite("slope", &preprocess::GroundFilterOptions::slope)
      .def_readwrite("max_window_m", &preprocess::GroundFilterOptions::max_window_m)
      .def_readwrite("elevation_threshold_m",
                     &preprocess::GroundFilterOptions::elevation_threshold_m)
      .def_readwrite("elevation_scalar", &preprocess::GroundFilterOptions::elevation_scalar);
  m.def(
      "ground_filter",
      [](const PointCloud& cloud, const preprocess::GroundFilterOptions& options,
         const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        preprocess::GroundFilterResult r;
        {
          py::gil_scoped_release release;
          r = preprocess::ground_filter(cloud, options, callback);
        }
        py::dict d;
        d["ground"] =
            py::array_t<std::uint8_t>(static_cast<py::ssize_t>(r.ground.size()), r.ground.data());
        d["ground_points"] = r.ground_points;
        d["non_ground_points"] = r.non_ground_points;
        d["dem"] = py::array_t<float>(
            {static_cast<py::ssize_t>(r.height), static_cast<py::ssize_t>(r.width)}, r.dem.data());
        d["grid_origin"] = std::vector<double>{r.grid_origin.x(), r.grid_origin.y()};
        d["cell_m"] = r.cell_m;
        d["elapsed_ms"] = r.elapsed_ms;
        return d;
      },
      py::arg("cloud"), py::arg("options") = preprocess::GroundFilterOptions(),
      py::arg("progress") = py::none(),
      "SMRF ground filter (Pingel et al. 2013): per-point ground mask, the DEM it used.");

  py::class_<preprocess::StatisticalOutlierOptions>(m, "StatisticalOutlierOptions")
      .def(py::init<>())
      .def_readwrite("k_neighbours", &preprocess::StatisticalOutlierOptions::k_neighbours)
      .def_readwrite("std_ratio", &preprocess::StatisticalOutlierOptions::std_ratio);
  py::class_<preprocess::RadiusOutlierOptions>(m, "RadiusOutlierOptions")
      .def(py::init<>())
      .def_readwrite("radius_m", &preprocess::RadiusOutlierOptions::radius_m)
      .def_readwrite("min_neighbours", &preprocess::RadiusOutlierOptions::min_neighbours);
  auto filter_dict = [](const preprocess::FilterResult& r) {
    py::dict d;
    d["keep"] = py::array_t<std::uint8_t>(static_cast<py::ssize_t>(r.keep.size()), r.keep.data());
    d["kept"] = r.kept;
    d["removed"] = r.removed;
    d["elapsed_ms"] = r.elapsed_ms;
    return d;
  };
  m.def(
      "statistical_outliers",
      [filter_dict](const PointCloud& cloud, const preprocess::StatisticalOutlierOptions& options) {
        preprocess::FilterResult r;
        {
          py::gil_scoped_release release;
          r = preprocess::statistical_outliers(cloud, options);
        }
        return filter_dict(r);
      },
      py::arg("cloud"), py::arg("options") = preprocess::StatisticalOutlierOptions(),
      "Statistical outlier removal; returns the keep mask and counts (apply with apply_mask).");
  m.def(
      "radius_outliers",
      [filter_dict](const PointCloud& cloud, const preprocess::RadiusOutlierOptions& options) {
        preprocess::FilterResult r;
        {
          py::gil_scoped_release release;
          r = preprocess::radius_outliers(cloud, options);
        }
        return filter_dict(r);
      },
      py::arg("cloud"), py::arg("options") = preprocess::RadiusOutlierOptions(),
      "Radius outlier removal; returns the keep mask and counts.");
  m.def(
      "crop_box",
      [filter_dict](const PointCloud& cloud, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
        return filter_dict(preprocess::crop_box(cloud, {lo, hi}));
      },
      py::arg("cloud"), py::arg("min"), py::arg("max"),
      "Mask of the points inside an axis-aligned box (absolute coordinates).");
  m.def(
      "crop_polygon",
      [filter_dict](const PointCloud& cloud, const std::vector<std::vector<Eigen::Vector2d>>& rings,
                    double z_min, double z_max) {
        preprocess::CropPolygon polygon;
        polygon.rings = rings;
        polygon.z_min = z_min;
        polygon.z_max = z_max;
        return filter_dict(preprocess::crop_polygon(cloud, polygon));
      },
      py::arg("cloud"), py::arg("rings"),
      py::arg("z_min") = -std::numeric_limits<double>::infinity(),
      py::arg("z_max") = std::numeric_limits<double>::infinity(),
      "Mask of the points inside a polygon (x-y, absolute; further rings are holes).");
  m.def(
      "apply_mask",
      [](PointCloud& cloud,
         const py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>& keep) {
        std::vector<std::uint8_t> mask(keep.data(), keep.data() + keep.size());
        preprocess::apply_mask(cloud, mask);
      },
      py::arg("cloud"), py::arg("keep"), "Keep the points whose mask entry is non-zero, in place.");

  py::class_<io::CameraIntrinsics>(m, "CameraIntrinsics")
      .def(py::init<>())
      .def_readwrite("width", &io::CameraIntrinsics::width)
      .def_readwrite("height", &io::CameraIntrinsics::height)
      .def_readwrite("fx", &io::CameraIntrinsics::fx)
      .def_readwrite("fy", &io::CameraIntrinsics::fy)
      .def_readwrite("cx", &io::CameraIntrinsics::cx)
      .def_readwrite("cy", &io::CameraIntrinsics::cy)
      .def_readwrite("distortion", &io::CameraIntrinsics::distortion,
                     "k1 k2 p1 p2 k3 k4 k5 k6 (OpenCV order)")
      .def("__repr__", [](const io::CameraIntrinsics& c) {
        return "<CameraIntrinsics " + std::to_string(c.width) + "x" + std::to_string(c.height) +
               " fx=" + std::to_string(c.fx) + " fy=" + std::to_string(c.fy) +
               " cx=" + std::to_string(c.cx) + " cy=" + std::to_string(c.cy) + ">";
      });
  py::class_<io::RgbdCalibration>(m, "RgbdCalibration")
      .def(py::init<>())
      .def_readwrite("depth", &io::RgbdCalibration::depth)
      .def_readwrite("color", &io::RgbdCalibration::color)
      .def_readwrite("T_color_depth", &io::RgbdCalibration::T_color_depth)
      .def_readwrite("depth_unit_m", &io::RgbdCalibration::depth_unit_m)
      .def_readwrite("source", &io::RgbdCalibration::source)
      .def_property_readonly("needs_frame_sizes",
                             [](const io::RgbdCalibration& c) { return !c.raw_azure_json.empty(); })
      .def(
          "resolved",
          [](const io::RgbdCalibration& c, int dw, int dh, int cw, int ch) {
            return io::resolve_for_frames(c, dw, dh, cw, ch);
          },
          py::arg("depth_width"), py::arg("depth_height"), py::arg("color_width") = 0,
          py::arg("color_height") = 0,
          "The intrinsics for frames of these sizes (Azure Kinect raw calibrations).");
  m.def("cached_memory_bytes", &cached_block_bytes,
        "Bytes of large buffers kept mapped for reuse by the next native job (at most 128 MiB).");
  m.def("release_cached_memory", &release_cached_blocks,
        "Returns the large buffers kept for reuse to the system (between jobs of a long-lived "
        "process such as a Blender session); the bytes released.");
  m.def("read_calibration", &io::read_calibration, py::arg("path"),
        "Intrinsics from PCL grabber XML, Open3D JSON, Azure Kinect JSON or TUM-style text.");
  m.def("parse_calibration", &io::parse_calibration, py::arg("text"),
        py::arg("name") = "calibration");
  m.def("preset_calibration", &io::preset_calibration, py::arg("name"),
        "Published calibrations: tum-fr1, tum-fr2, tum-fr3, kinect.");
  py::class_<io::RgbdOptions>(m, "RgbdOptions")
      .def(py::init<>())
      .def_readwrite("min_depth_m", &io::RgbdOptions::min_depth_m)
      .def_readwrite("max_depth_m", &io::RgbdOptions::max_depth_m)
      .def_readwrite("edge_jump_ratio", &io::RgbdOptions::edge_jump_ratio)
      .def_readwrite("stride", &io::RgbdOptions::stride)
      .def_readwrite("drop_uncoloured", &io::RgbdOptions::drop_uncoloured);
  m.def(
      "rgbd_to_cloud",
      [](const std::string& depth_path, const std::optional<std::string>& color_path,
         const io::RgbdCalibration& calibration, const io::RgbdOptions& options) {
        io::RgbdFrameResult r;
        {
          py::gil_scoped_release release;
          const io::Image depth = io::read_image(depth_path);
          std::optional<io::Image> color;
          if (color_path) color = io::read_image(*color_path);
          try {
            r = io::depth_to_cloud(depth, color ? &*color : nullptr, calibration, options);
          } catch (const std::invalid_argument& e) {
            throw std::invalid_argument(depth_path + ": " + e.what());
          }
        }
        py::dict d = frame_report(r);
        return py::make_tuple(std::move(r.cloud), d);
      },
      py::arg("depth_path"), py::arg("color_path"), py::arg("calibration"),
      py::arg("options") = io::RgbdOptions(),
      "Back-project a depth frame (16-bit PNG/TIFF) coloured by a colour frame; camera frame.");
  py::class_<io::MkvReader>(m, "MkvReader",
                            "An Azure Kinect / Orbbec Femto recording (.mkv), read a capture at "
                            "a time: depth (b16g) with the colour frame nearest in time.")
      .def(py::init<const std::string&>(), py::arg("path"))
      .def_property_readonly("path", &io::MkvReader::path)
      .def_property_readonly("tracks",
                             [](const io::MkvReader& r) {
                               py::list tracks;
                               for (const io::MkvTrack& t : r.tracks()) tracks.append(track_dict(t));
                               return tracks;
                             })
      .def_property_readonly("depth_track",
                             [](const io::MkvReader& r) { return track_dict(r.depth_track()); })
      .def_property_readonly("color_track",
                             [](const io::MkvReader& r) -> py::object {
                               if (r.color_track() == nullptr) return py::none();
                               return track_dict(*r.color_track());
                             })
      .def_property_readonly("calibration_json", [](const io::MkvReader& r) {
        return py::bytes(r.calibration_json());
      })
      .def_property_readonly("duration_s", &io::MkvReader::duration_s)
      .def(
          "next_frame",
          [](io::MkvReader& r) -> py::object {
            std::optional<io::MkvFrame> frame;
            {
              py::gil_scoped_release release;
              frame = r.next();
            }
            if (!frame) return py::none();
            py::dict d = mkv_frame_dict(*frame);
            d["depth"] = image_array(frame->depth);
            d["color"] = frame->color ? image_array(*frame->color) : py::object(py::none());
            return d;
          },
          "The next capture as arrays (depth uint16, colour uint8 RGB or None), or None at the "
          "end.")
      .def(
          "skip_frame",
          [](io::MkvReader& r) {
            py::gil_scoped_release release;
            return r.next(false).has_value();
          },
          "Pass over the next capture without decoding it; False at the end.")
      .def(
          "next_cloud",
          [](io::MkvReader& r, const io::RgbdCalibration& calibration,
             const io::RgbdOptions& options) -> py::object {
            std::optional<io::MkvFrame> frame;
            io::RgbdFrameResult result;
            {
              py::gil_scoped_release release;
              frame = r.next();
              if (frame) {
                try {
                  result = io::depth_to_cloud(frame->depth, frame->color ? &*frame->color : nullptr,
                                              calibration, options);
                } catch (const std::invalid_argument& e) {
                  throw std::invalid_argument(r.path() + ": frame " + std::to_string(frame->index) +
                                              ": " + e.what());
                }
              }
            }
            if (!frame) return py::none();
            py::dict report = frame_report(result);
            return py::make_tuple(mkv_frame_dict(*frame), std::move(result.cloud), report);
          },
          py::arg("calibration"), py::arg("options") = io::RgbdOptions(),
          "The next capture back-projected: (frame info, cloud in the camera frame, report), or "
          "None at the end.");
  m.def(
      "read_image",
      [](const std::string& path) {
        io::Image image;
        {
          py::gil_scoped_release release;
          image = io::read_image(path);
        }
        return image_array(image);
      },
      py::arg("path"), "Decode a PNG, JPEG or TIFF into a numpy array (uint8 or uint16).");

  m.def(
      "write_png",
      [](py::array image_in, const std::string& path) {
        io::Image image;
        if (image_in.ndim() < 2 || image_in.ndim() > 3)
          throw std::invalid_argument("a PNG is an array of shape (H, W) or (H, W, channels)");
        image.height = static_cast<int>(image_in.shape(0));
        image.width = static_cast<int>(image_in.shape(1));
        image.channels = image_in.ndim() == 3 ? static_cast<int>(image_in.shape(2)) : 1;
        if (py::isinstance<py::array_t<std::uint16_t>>(image_in)) {
          image.bits = 16;
          auto a = py::array_t<std::uint16_t, py::array::c_style>::ensure(image_in);
          image.data16.assign(a.data(), a.data() + a.size());
        } else if (py::isinstance<py::array_t<std::uint8_t>>(image_in)) {
          auto a = py::array_t<std::uint8_t, py::array::c_style>::ensure(image_in);
          image.data8.assign(a.data(), a.data() + a.size());
        } else {
          throw std::invalid_argument("a PNG is written from uint8 or uint16 pixels");
        }
        py::gil_scoped_release release;
        io::write_png(image, path);
      },
      py::arg("image"), py::arg("path"),
      "Write uint8 grey/RGB/RGBA or uint16 grey pixels as a PNG atomically.");

  m.def(
      "write_ply",
      [](const PointCloud& cloud, const std::string& path, const io::PlyWriteOptions& options) {
        py::gil_scoped_release release;
        io::write_ply(cloud, path, options);
      },
      py::arg("cloud"), py::arg("path"), py::arg("options") = io::PlyWriteOptions(),
      "Write a PLY atomically (temporary file, then rename), keeping the float64 origin.");

  verdant::bindings::bind_registration(m);
  verdant::bindings::bind_surface(m);
  verdant::bindings::bind_layout(m);
  verdant::bindings::bind_cad(m);
}
