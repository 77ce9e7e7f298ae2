// SPDX-License-Identifier: Apache-2.0
// lskit/nanovdb_io.h — writing grids as NanoVDB files (.nvdb), for GPU renderers and simulators
// (NVIDIA Warp, Omniverse, fVDB, Cycles) that read NanoVDB rather than OpenVDB.
//
// The conversion is OpenVDB 10's own (nanovdb/util/OpenToNanoVDB.h, with its default statistics
// and checksum), the file format NanoVDB's (nanovdb/util/IO.h, uncompressed: every reader opens
// it), written atomically (atomic_file.h). Float grids are stored either as 32-bit floats (the
// values bit for bit) or quantized per leaf: Fp16/Fp8/Fp4 map each leaf's value range [min, max]
// onto 2^16/2^8/2^4 levels (rounded to the nearest, no dithering), so a value is off by at most
// half a level, (max − min) / (2 · (2^bits − 1)), of its own leaf, plus the float rounding of the
// value NanoVDB reconstructs (about one ulp of the value: it matters for Fp16 only); FpN picks 1 to 16 bits per
// leaf so that every value is within `tolerance` (world units for a level set). Grids of other
// value types (Vec3f gradients and normals) are always stored as they are.
#pragma once

#include <openvdb/openvdb.h>

#include <string>

namespace lskit {

enum class NanoVdbCodec {
    Float, ///< 32-bit floats: bit-exact
    Fp16,  ///< 16-bit per-leaf quantization
    Fp8,   ///< 8-bit
    Fp4,   ///< 4-bit
    FpN,   ///< variable bit rate within an absolute tolerance
};

/// Parses "float", "fp16", "fp8", "fp4" or "fpn"; throws InputError naming the accepted words.
NanoVdbCodec parseNanoVdbCodec(const std::string& word);
const char* nanoVdbCodecName(NanoVdbCodec codec);

struct NanoVdbWriteOptions {
    NanoVdbCodec codec = NanoVdbCodec::Float;
    /// FpN only: the largest absolute error of any value, in the grid's value units (world units
    /// for a level set), > 0. 0 means NanoVDB's default: 0.1 voxel for a level set, 0.01 for a fog
    /// volume.
    double tolerance = 0;
};

/// The half level of a fixed-rate codec for a leaf whose values span [lo, hi]:
/// (hi − lo) / (2 · (2^bits − 1)), the largest error of any of its values (0 for Float; for FpN
/// the tolerance instead). What the tests check each quantized value against.
double nanoVdbQuantizationBound(NanoVdbCodec codec, float lo, float hi);

/// Converts `grids` (float, double, int, Vec3f, Vec3d, bool, mask grids: those openToNanoVDB
/// supports) and writes them to `path`, in order, as one NanoVDB file. Throws InputError for an
/// empty list, a grid type NanoVDB cannot hold, or a negative or non-finite tolerance; IoError (nothing written, an existing file untouched) when the file cannot be written.
void writeNanoVdb(const std::string& path, const openvdb::GridCPtrVec& grids, const NanoVdbWriteOptions& options = {});

} // namespace lskit
