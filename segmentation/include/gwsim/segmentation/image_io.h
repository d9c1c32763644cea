#pragma once
// Readers and writers of 3D images: MetaImage (.mha/.mhd), NRRD (.nrrd/.nhdr), NIfTI-1
// (.nii/.nii.gz), DICOM CT series (a folder) and PNG/TIFF slice stacks (a folder).
//
// Every reader returns an ImageVolume (float voxels) in gwsim's world frame: LPS, millimetres.
// Formats in RAS (NIfTI, NRRD "right-anterior-superior") are converted on the way in; every
// writer writes LPS (NIfTI: RAS, as the format requires).
//
// Errors: bad input throws gwsim::InvalidInputError whose what() names the file and says what
// is wrong (missing or truncated data, corrupt header, unknown element type, impossible or
// huge dims refused before allocating, NaN/zero/negative spacing, mixed DICOM series...).
// The operating system refusing a read or write throws gwsim::IoError. Writers are atomic: a
// file appears complete or not at all; folders are filled beside the target and renamed.

#include <gwsim/core/file_util.h>
#include <gwsim/core/volume.h>

#include <Eigen/Core>

#include <filesystem>
#include <optional>
#include <string>

namespace gwsim::segmentation {

/// The on-disk formats known to read_volume / write_volume.
enum class VolumeFormat {
  Auto,         ///< decide from the path (extension, or folder contents)
  MetaImage,    ///< .mha (header + data in one file) or .mhd (+ separate .raw/.zraw)
  Nrrd,         ///< .nrrd (attached data) or .nhdr (+ detached data file)
  Nifti,        ///< .nii or .nii.gz (NIfTI-1 single file)
  DicomSeries,  ///< a folder of DICOM slice files (one series)
  SliceStack,   ///< a folder of 2D PNG/TIFF slices, ordered by natural file-name order
};

/// "metaimage", "nrrd", "nifti", "dicom", "slice-stack" ("auto" for Auto).
std::string to_string(VolumeFormat format);

/// Name of the slice-stack sidecar file (JSON) that read_slice_stack looks for in the folder
/// and write_slice_stack writes. Its fields (all optional except where noted):
///   "format": "gwsim-slice-stack", "version": 1,
///   "spacing_mm":  [si, sj, sk]   voxel size along image columns, image rows, slices (mm, > 0)
///   "origin_mm":   [x, y, z]      LPS world position of voxel (0,0,0) of the first slice (mm)
///   "axis_directions": [[..],[..],[..]]  LPS unit vectors of the i (column), j (row) and k
///                                  (slice) axes; default identity
///   "rescale_slope": a, "rescale_intercept": b   value = a * stored + b (e.g. HU); default 1, 0
///   "files": ["slice_0000.png", ...]  the slice files in order (informative; when present the
///                                  reader checks that the folder's natural order matches it)
inline constexpr const char* kSliceStackSidecarName = "gwsim-stack.json";

/// Placement of a slice stack (PNG/TIFF files carry no geometry). Fields given here override
/// the sidecar; a stack with neither a spacing here nor a sidecar spacing is rejected.
struct SliceStackOptions {
  std::optional<Eigen::Vector3d> spacing_mm;  ///< (column, row, slice) voxel size, mm, > 0
  std::optional<Eigen::Vector3d> origin_mm;   ///< LPS position of the first voxel, mm
  std::optional<double> rescale_slope;        ///< value = slope * stored + intercept
  std::optional<double> rescale_intercept;
};

/// Options of every reader.
struct VolumeReadOptions {
  ReadLimits limits;               ///< refuse dims/payloads above these before allocating
  SliceStackOptions slice_stack;   ///< used by slice stacks only
};

/// Format of `path` as read_volume sees it: by extension for files (.mha .mhd .nrrd .nhdr
/// .nii .nii.gz), by contents for folders (DICOM series if any file carries the DICOM "DICM"
/// preamble, else a slice stack if it holds .png/.tif/.tiff files). Throws InvalidInputError
/// when the path does not exist or the format is not recognised.
VolumeFormat detect_volume_format(const std::filesystem::path& path);

/// Reads a volume of any supported format (see detect_volume_format). Values as stored after
/// the format's rescale (NIfTI scl_slope/inter, DICOM rescale -> Hounsfield units, slice-stack
/// sidecar rescale). World frame LPS, mm. Throws InvalidInputError / IoError (see top).
ImageVolume read_volume(const std::filesystem::path& path, const VolumeReadOptions& options = {});

/// Reads a volume (read_volume) as a mask: voxel 1 where the value is nonzero, else 0.
/// For a level set (negative inside) threshold read_volume's result instead.
Mask read_mask(const std::filesystem::path& path, const VolumeReadOptions& options = {});

/// MetaImage .mha/.mhd: ElementDataFile LOCAL or one separate data file (relative to the
/// header), raw or zlib (CompressedData = True), MET_UCHAR/CHAR/SHORT/USHORT/INT/UINT/
/// LONG_LONG/ULONG_LONG/FLOAT/DOUBLE, either byte order, NDims 2 or 3 (2: one slice).
/// TransformMatrix is read as ITK writes it: its values, three at a time, are the world
/// directions of the i, j and k axes (the columns of Volume::direction). Offset (or
/// Position/Origin) is the LPS world position of voxel (0,0,0).
ImageVolume read_metaimage(const std::filesystem::path& path, const VolumeReadOptions& options = {});

/// NRRD .nrrd (attached) / .nhdr (detached "data file"): encodings raw, gzip, ascii; all
/// scalar types; endian little/big; "space directions" + "space origin" with space
/// left-posterior-superior (LPS), right-anterior-superior (RAS, converted to LPS) or a bare
/// "space dimension: 3" (taken as LPS); or "spacings" (axis-aligned). "space units" mm/cm/m/um.
ImageVolume read_nrrd(const std::filesystem::path& path, const VolumeReadOptions& options = {});

/// NIfTI-1 .nii / .nii.gz (either byte order): datatypes uint8, int8, int16, uint16, int32,
/// uint32, int64, uint64, float32, float64; scl_slope/scl_inter applied (slope 0 = none);
/// placement from the sform when sform_code > 0, else the qform quaternion (qform_code > 0),
/// else pixdim alone; xyzt_units metre/micron scaled to mm; RAS converted to LPS. 4D and
/// higher only when the extra dimensions are 1.
ImageVolume read_nifti(const std::filesystem::path& path, const VolumeReadOptions& options = {});

/// A DICOM series in `folder` (files with the "DICM" preamble; DICOMDIR is skipped), read with
/// GDCM. Slices are ordered by ImagePositionPatient projected on the slice normal
/// (ImageOrientationPatient row x column), not by file name. Spacing: PixelSpacing in-plane,
/// the distance between successive positions across slices (single slice: SliceThickness).
/// Direction: i along the row cosines, j along the column cosines, k along the slice stacking
/// direction (the normal, unless the positions are sheared as with gantry tilt). Values are
/// stored * RescaleSlope + RescaleIntercept (Hounsfield units for CT). Throws
/// InvalidInputError for more than one SeriesInstanceUID, slices of different size, pixel type
/// or orientation, duplicate or unevenly spaced positions, colour or multi-frame images.
ImageVolume read_dicom_series(const std::filesystem::path& folder, const VolumeReadOptions& options = {});

/// A folder of 2D grayscale PNG/TIFF slices (8 or 16 bit, also 16-bit signed or 32-bit float
/// TIFF), read with OpenCV, ordered naturally by file name (slice2 before slice10). Image
/// column -> i, row -> j, file -> k. Geometry and rescale from options.slice_stack, else from
/// the sidecar kSliceStackSidecarName. All slices must have the same size and type.
ImageVolume read_slice_stack(const std::filesystem::path& folder, const VolumeReadOptions& options = {});

/// MetaImage writer options.
struct MetaImageWriteOptions {
  bool compress = true;  ///< zlib (CompressedData = True)
};
/// Writes .mha (LOCAL data) or .mhd (+ "<stem>.raw", or "<stem>.zraw" when compressed).
/// float -> MET_FLOAT, Mask -> MET_UCHAR. Geometry written with full double precision.
/// Throws InvalidInputError for another extension or an empty/inconsistent volume.
void write_metaimage(const std::filesystem::path& path, const ImageVolume& volume,
                     const MetaImageWriteOptions& options = {});
void write_metaimage(const std::filesystem::path& path, const Mask& mask, const MetaImageWriteOptions& options = {});

/// NRRD writer options.
struct NrrdWriteOptions {
  bool gzip = true;  ///< encoding gzip, else raw
};
/// Writes .nrrd (attached data) or .nhdr (+ "<stem>.raw" / "<stem>.raw.gz"); space
/// left-posterior-superior, space directions = direction * diag(spacing).
void write_nrrd(const std::filesystem::path& path, const ImageVolume& volume, const NrrdWriteOptions& options = {});
void write_nrrd(const std::filesystem::path& path, const Mask& mask, const NrrdWriteOptions& options = {});

/// Writes NIfTI-1 .nii or .nii.gz (gzip by extension), float32 (Mask: uint8), units mm, RAS.
/// sform (code 1) holds the exact affine; the qform (code 1) is also written when the
/// direction is orthonormal. Note NIfTI-1 stores geometry as float32 (~1e-7 relative).
void write_nifti(const std::filesystem::path& path, const ImageVolume& volume);
void write_nifti(const std::filesystem::path& path, const Mask& mask);

/// Slice-stack writer options.
struct SliceStackWriteOptions {
  std::string file_prefix = "slice_";  ///< files <prefix>0000.png, <prefix>0001.png, ...
  /// Stored = round((value - intercept) / slope) as uint16. Unset: chosen from the value range
  /// (slope 1 when all values are integers spanning <= 65535, so values round-trip exactly).
  std::optional<double> rescale_slope;
  std::optional<double> rescale_intercept;
};
/// Writes `folder` as 16-bit PNG slices (Mask: 8-bit, 0/1) plus the sidecar with spacing,
/// origin, axis directions and rescale, so read_slice_stack restores the volume. The folder is
/// filled beside and renamed into place; an existing folder is replaced only when it holds
/// nothing but files this writer would write. Throws InvalidInputError when a value does not
/// fit the chosen rescale (or is NaN).
void write_slice_stack(const std::filesystem::path& folder, const ImageVolume& volume,
                       const SliceStackWriteOptions& options = {});
void write_slice_stack(const std::filesystem::path& folder, const Mask& mask, const SliceStackWriteOptions& options = {});

/// DICOM writer options.
struct DicomWriteOptions {
  std::string patient_name = "GWSIM^PHANTOM";
  std::string patient_id = "GWSIM0001";
  std::string series_description = "gwsim";
  std::string file_prefix = "IM";      ///< files <prefix>0001.dcm, <prefix>0002.dcm, ...
  /// Stored = round((value - intercept) / slope) as int16. Unset: chosen from the value range
  /// (slope 1 when all values are integers spanning <= 65535, e.g. HU, so they round-trip).
  std::optional<double> rescale_slope;
  std::optional<double> rescale_intercept;
};
/// Writes `folder` as a DICOM CT Image Storage series (one file per k slice, 16-bit signed,
/// explicit VR little endian, MONOCHROME2) with GDCM: ImagePositionPatient per slice,
/// ImageOrientationPatient from direction columns i and j, PixelSpacing, SliceThickness,
/// RescaleSlope/Intercept, fresh Study/Series/FrameOfReference UIDs. Readers order slices
/// along the normal i x j, so a left-handed direction (k . (i x j) < 0) reads back with k
/// reversed (the same world image); k in the slice plane throws InvalidInputError.
/// Geometry is stored as DICOM decimal strings (16 characters, ~1e-10 relative). Folder
/// replacement as write_slice_stack.
void write_dicom_series(const std::filesystem::path& folder, const ImageVolume& volume,
                        const DicomWriteOptions& options = {});
void write_dicom_series(const std::filesystem::path& folder, const Mask& mask, const DicomWriteOptions& options = {});

/// Options of write_volume.
struct VolumeWriteOptions {
  VolumeFormat format = VolumeFormat::Auto;  ///< Auto: from the extension (.mha .mhd .nrrd .nhdr .nii .nii.gz)
  bool compress = true;                      ///< MetaImage/NRRD compression (NIfTI: by extension)
};
/// Writes a volume in the format of `options.format` or of the path's extension. A folder
/// format (DicomSeries, SliceStack) must be named explicitly. Throws InvalidInputError for an
/// unknown extension.
void write_volume(const std::filesystem::path& path, const ImageVolume& volume, const VolumeWriteOptions& options = {});
void write_volume(const std::filesystem::path& path, const Mask& mask, const VolumeWriteOptions& options = {});

}  // namespace gwsim::segmentation
