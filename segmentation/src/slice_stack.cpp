// Folders of 2D PNG/TIFF slices (OpenCV), with the gwsim-stack.json sidecar for geometry.

#include "gwsim/segmentation/image_io.h"

#include "image_io_internal.h"

#include <gwsim/core/error.h>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

namespace gwsim::segmentation {

namespace fs = std::filesystem;
using namespace detail;

namespace {

/// Natural order: digit runs compare by value ("slice2" < "slice10"), the rest bytewise.
bool natural_less(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const bool da = std::isdigit(static_cast<unsigned char>(a[i])), db = std::isdigit(static_cast<unsigned char>(b[j]));
    if (da && db) {
      std::size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      std::size_t is = i, js = j;
      while (is + 1 < ie && a[is] == '0') ++is;
      while (js + 1 < je && b[js] == '0') ++js;
      const std::size_t la = ie - is, lb = je - js;
      if (la != lb) return la < lb;
      const int c = a.compare(is, la, b, js, lb);
      if (c != 0) return c < 0;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  if ((a.size() - i) != (b.size() - j)) return (a.size() - i) < (b.size() - j);
  return a < b;  // e.g. "s01" vs "s1": any fixed order
}

bool is_slice_file(const fs::path& p) {
  const std::string name = p.filename().string();
  if (name.empty() || name[0] == '.') return false;
  const std::string ext = lower_extension(p);
  return ext == ".png" || ext == ".tif" || ext == ".tiff";
}

Eigen::Vector3d json_vector3(const nlohmann::json& j, const std::string& source, const char* key) {
  if (!j.is_array() || j.size() != 3)
    throw InvalidInputError(source, std::string("'") + key + "' must be an array of 3 numbers");
  Eigen::Vector3d v;
  for (int a = 0; a < 3; ++a) {
    if (!j[static_cast<std::size_t>(a)].is_number())
      throw InvalidInputError(source, std::string("'") + key + "' must be an array of 3 numbers");
    v[a] = j[static_cast<std::size_t>(a)].get<double>();
  }
  return v;
}

struct Sidecar {
  std::optional<Eigen::Vector3d> spacing_mm, origin_mm;
  Eigen::Matrix3d direction = Eigen::Matrix3d::Identity();
  double slope = 1.0, intercept = 0.0;
  std::vector<std::string> files;
};

Sidecar read_sidecar(const fs::path& file) {
  const std::string source = file.string();
  Sidecar s;
  nlohmann::json j;
  try {
    const auto bytes = read_file_bytes(file, 64 << 20);
    j = nlohmann::json::parse(bytes.begin(), bytes.end());
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInputError(source, std::string("sidecar is not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw InvalidInputError(source, "sidecar must be a JSON object");
  if (j.contains("format") && j["format"] != "gwsim-slice-stack")
    throw InvalidInputError(source, "sidecar 'format' is not \"gwsim-slice-stack\"");
  if (j.contains("spacing_mm")) s.spacing_mm = json_vector3(j["spacing_mm"], source, "spacing_mm");
  if (j.contains("origin_mm")) s.origin_mm = json_vector3(j["origin_mm"], source, "origin_mm");
  if (j.contains("axis_directions")) {
    const auto& d = j["axis_directions"];
    if (!d.is_array() || d.size() != 3)
      throw InvalidInputError(source, "'axis_directions' must hold 3 vectors (the i, j, k axes)");
    for (int c = 0; c < 3; ++c) s.direction.col(c) = json_vector3(d[static_cast<std::size_t>(c)], source, "axis_directions");
  }
  for (const char* key : {"rescale_slope", "rescale_intercept"}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_number()) throw InvalidInputError(source, std::string("'") + key + "' must be a number");
    (std::string(key) == "rescale_slope" ? s.slope : s.intercept) = j[key].get<double>();
  }
  if (!std::isfinite(s.slope) || s.slope == 0.0 || !std::isfinite(s.intercept))
    throw InvalidInputError(source, "rescale_slope must be finite and nonzero, rescale_intercept finite");
  if (j.contains("files")) {
    if (!j["files"].is_array()) throw InvalidInputError(source, "'files' must be an array of file names");
    for (const auto& f : j["files"]) {
      if (!f.is_string()) throw InvalidInputError(source, "'files' must be an array of file names");
      s.files.push_back(f.get<std::string>());
    }
  }
  return s;
}

/// PNG width/height from the IHDR chunk, without decoding (so huge images are refused first).
bool png_size(const fs::path& file, std::int64_t& width, std::int64_t& height) {
  std::ifstream in(file, std::ios::binary);
  unsigned char b[24];
  if (!in.read(reinterpret_cast<char*>(b), sizeof(b))) return false;
  static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (std::memcmp(b, kSig, 8) != 0 || std::memcmp(b + 12, "IHDR", 4) != 0) return false;
  width = (std::int64_t{b[16]} << 24) | (b[17] << 16) | (b[18] << 8) | b[19];
  height = (std::int64_t{b[20]} << 24) | (b[21] << 16) | (b[22] << 8) | b[23];
  return true;
}

std::string cv_type_name(int depth) {
  switch (depth) {
    case CV_8U: return "8-bit unsigned";
    case CV_8S: return "8-bit signed";
    case CV_16U: return "16-bit unsigned";
    case CV_16S: return "16-bit signed";
    case CV_32S: return "32-bit signed";
    case CV_32F: return "32-bit float";
    case CV_64F: return "64-bit float";
    default: return "unknown";
  }
}

}  // namespace

ImageVolume read_slice_stack(const fs::path& folder, const VolumeReadOptions& options) {
  const std::string source = folder.string();
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InvalidInputError(source, "slice-stack folder does not exist");
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(folder, ec))
    if (entry.is_regular_file() && is_slice_file(entry.path())) names.push_back(entry.path().filename().string());
  if (ec) throw IoError(source, "cannot list folder: " + ec.message());
  if (names.empty()) throw InvalidInputError(source, "folder holds no .png/.tif/.tiff slices");
  std::sort(names.begin(), names.end(), natural_less);

  Sidecar sidecar;
  const fs::path sidecar_path = folder / kSliceStackSidecarName;
  if (fs::is_regular_file(sidecar_path, ec)) {
    sidecar = read_sidecar(sidecar_path);
    if (!sidecar.files.empty() && sidecar.files != names)
      throw InvalidInputError(sidecar_path.string(),
                              "the sidecar lists " + std::to_string(sidecar.files.size()) +
                                  " files that differ from the folder's " + std::to_string(names.size()) +
                                  " slices (stray or missing files?)");
  }
  const SliceStackOptions& so = options.slice_stack;
  ImageVolume volume;
  if (so.spacing_mm) volume.spacing_mm = *so.spacing_mm;
  else if (sidecar.spacing_mm) volume.spacing_mm = *sidecar.spacing_mm;
  else
    throw InvalidInputError(source, std::string("voxel spacing unknown: give SliceStackOptions::spacing_mm or a ") +
                                        kSliceStackSidecarName + " sidecar with \"spacing_mm\"");
  volume.origin_mm = so.origin_mm ? *so.origin_mm : sidecar.origin_mm.value_or(Eigen::Vector3d::Zero());
  volume.direction = sidecar.direction;
  const double slope = so.rescale_slope.value_or(sidecar.slope);
  const double intercept = so.rescale_intercept.value_or(sidecar.intercept);
  if (!std::isfinite(slope) || slope == 0.0 || !std::isfinite(intercept))
    throw InvalidInputError(source, "rescale slope must be finite and nonzero, intercept finite");
  check_geometry(source, volume.spacing_mm, volume.origin_mm, volume.direction);

  const fs::path first = folder / names.front();
  std::int64_t width = 0, height = 0;
  const auto nslices = static_cast<std::int64_t>(names.size());
  if (png_size(first, width, height)) check_dims(first.string(), {width, height, nslices}, 4, options.limits);

  cv::Mat ref;
  for (std::size_t k = 0; k < names.size(); ++k) {
    const fs::path file = folder / names[k];
    const std::string fsrc = file.string();
    cv::Mat img;
    try {
      img = cv::imread(fsrc, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception& e) {
      throw InvalidInputError(fsrc, std::string("cannot decode image: ") + e.what());
    }
    if (img.empty()) throw InvalidInputError(fsrc, "cannot decode image (corrupt, truncated or unsupported)");
    if (img.channels() != 1)
      throw InvalidInputError(fsrc, "image has " + std::to_string(img.channels()) + " channels (grayscale needed)");
    const int depth = img.depth();
    if (depth != CV_8U && depth != CV_16U && depth != CV_16S && depth != CV_32F)
      throw InvalidInputError(fsrc, "pixel type " + cv_type_name(depth) + " not supported (8/16-bit or float)");
    if (k == 0) {
      ref = img;
      volume.dims = {img.cols, img.rows, nslices};
      check_dims(fsrc, volume.dims, 4, options.limits);
      volume.voxels.resize(volume.voxel_count());
    } else if (img.cols != ref.cols || img.rows != ref.rows || img.type() != ref.type()) {
      throw InvalidInputError(fsrc, "slice is " + std::to_string(img.cols) + " x " + std::to_string(img.rows) + " " +
                                        cv_type_name(depth) + ", but " + names.front() + " is " +
                                        std::to_string(ref.cols) + " x " + std::to_string(ref.rows) + " " +
                                        cv_type_name(ref.depth()) + " (all slices must match)");
    }
    cv::Mat as_double;
    img.convertTo(as_double, CV_64F, slope, intercept);
    float* out = volume.voxels.data() + static_cast<std::size_t>(k) * static_cast<std::size_t>(img.cols) *
                                            static_cast<std::size_t>(img.rows);
    for (int r = 0; r < img.rows; ++r) {
      const double* row = as_double.ptr<double>(r);
      for (int c = 0; c < img.cols; ++c) out[static_cast<std::size_t>(r) * static_cast<std::size_t>(img.cols) + static_cast<std::size_t>(c)] = static_cast<float>(row[c]);
    }
  }
  return volume;
}

namespace {

std::string slice_name(const std::string& prefix, std::int64_t k, std::int64_t count) {
  const int width = std::max<int>(4, static_cast<int>(std::to_string(count - 1).size()));
  std::string digits = std::to_string(k);
  digits.insert(0, static_cast<std::size_t>(std::max<int>(0, width - static_cast<int>(digits.size()))), '0');
  return prefix + digits + ".png";
}

bool written_by_stack_writer(const fs::path& p, const std::string& prefix) {
  const std::string name = p.filename().string();
  if (name == kSliceStackSidecarName) return true;
  if (name.size() <= prefix.size() + 4 || name.compare(0, prefix.size(), prefix) != 0) return false;
  if (name.compare(name.size() - 4, 4, ".png") != 0) return false;
  for (std::size_t i = prefix.size(); i + 4 < name.size(); ++i)
    if (!std::isdigit(static_cast<unsigned char>(name[i]))) return false;
  return true;
}

template <class T>
void write_slice_stack_impl(const fs::path& folder, const Volume<T>& volume, const SliceStackWriteOptions& options) {
  const std::string target = folder.string();
  check_writable(target, volume);
  if (volume.dims[0] > std::numeric_limits<int>::max() / 2 || volume.dims[1] > std::numeric_limits<int>::max() / 2)
    throw InvalidInputError(target, "slice too large for an image file");
  constexpr bool is_mask = std::is_same_v<T, std::uint8_t>;
  double slope = 1.0, intercept = 0.0;
  if constexpr (!is_mask) {
    const auto [lo, hi, integral] = stored_value_range(volume.voxels, target, "PNG");
    if (options.rescale_slope || options.rescale_intercept) {
      slope = options.rescale_slope.value_or(1.0);
      intercept = options.rescale_intercept.value_or(0.0);
      check_rescale(slope, intercept, target);
    } else if (integral && hi - lo <= 65535.0) {
      intercept = lo;
    } else {
      intercept = lo;
      slope = hi > lo ? (hi - lo) / 65535.0 : 1.0;
    }
  } else {
    if (options.rescale_slope || options.rescale_intercept)
      throw InvalidInputError(target, "a mask is written as 0/1 without rescale");
  }

  const std::int64_t nx = volume.dims[0], ny = volume.dims[1], nz = volume.dims[2];
  nlohmann::json sidecar;
  sidecar["format"] = "gwsim-slice-stack";
  sidecar["version"] = 1;
  sidecar["spacing_mm"] = {volume.spacing_mm[0], volume.spacing_mm[1], volume.spacing_mm[2]};
  sidecar["origin_mm"] = {volume.origin_mm[0], volume.origin_mm[1], volume.origin_mm[2]};
  nlohmann::json axes = nlohmann::json::array();
  for (int c = 0; c < 3; ++c) axes.push_back({volume.direction(0, c), volume.direction(1, c), volume.direction(2, c)});
  sidecar["axis_directions"] = axes;
  sidecar["rescale_slope"] = slope;
  sidecar["rescale_intercept"] = intercept;
  nlohmann::json files = nlohmann::json::array();
  for (std::int64_t k = 0; k < nz; ++k) files.push_back(slice_name(options.file_prefix, k, nz));
  sidecar["files"] = files;

  write_folder_atomically(
      folder,
      [&](const fs::path& tmp) {
        cv::Mat img(static_cast<int>(ny), static_cast<int>(nx), is_mask ? CV_8U : CV_16U);
        for (std::int64_t k = 0; k < nz; ++k) {
          for (std::int64_t j = 0; j < ny; ++j) {
            for (std::int64_t i = 0; i < nx; ++i) {
              const T v = volume.at(i, j, k);
              if constexpr (is_mask) {
                img.at<std::uint8_t>(static_cast<int>(j), static_cast<int>(i)) = v;
              } else {
                const double stored = std::round((static_cast<double>(v) - intercept) / slope);
                if (!(stored >= 0.0 && stored <= 65535.0))
                  throw InvalidInputError(target, "value " + format_double(v) + " does not fit 16 bits with slope " +
                                                      format_double(slope) + " and intercept " +
                                                      format_double(intercept));
                img.at<std::uint16_t>(static_cast<int>(j), static_cast<int>(i)) = static_cast<std::uint16_t>(stored);
              }
            }
          }
          const fs::path file = tmp / slice_name(options.file_prefix, k, nz);
          bool ok = false;
          try {
            ok = cv::imwrite(file.string(), img, {cv::IMWRITE_PNG_COMPRESSION, 3});
          } catch (const cv::Exception& e) {
            throw IoError(file.string(), std::string("cannot write PNG: ") + e.what());
          }
          if (!ok) throw IoError(file.string(), "cannot write PNG");
        }
        const std::string text = sidecar.dump(2) + "\n";
        write_file_atomically(tmp / kSliceStackSidecarName, [&](std::ostream& out) { out << text; });
      },
      [&](const fs::path& p) { return written_by_stack_writer(p, options.file_prefix); });
}

}  // namespace

void write_slice_stack(const fs::path& folder, const ImageVolume& volume, const SliceStackWriteOptions& options) {
  write_slice_stack_impl(folder, volume, options);
}
void write_slice_stack(const fs::path& folder, const Mask& mask, const SliceStackWriteOptions& options) {
  write_slice_stack_impl(folder, mask, options);
}

}  // namespace gwsim::segmentation
