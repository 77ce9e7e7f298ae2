// SPDX-License-Identifier: Apache-2.0
// NanoVDB files through OpenVDB 10's converter (see lskit/nanovdb_io.h).
#include "lskit/nanovdb_io.h"

#include "lskit/atomic_file.h"
#include "lskit/error.h"

#include <nanovdb/util/IO.h>
#include <nanovdb/util/OpenToNanoVDB.h>

#include <cmath>
#include <fstream>
#include <vector>

namespace lskit {

namespace {

using Handle = nanovdb::GridHandle<nanovdb::HostBuffer>;

template <typename NanoBuildT>
Handle quantized(const openvdb::FloatGrid& grid, double tolerance)
{
    nanovdb::OpenToNanoVDB<float, NanoBuildT, nanovdb::AbsDiff> convert;
    convert.enableDithering(false); // nearest level: the error bound of nanovdb_io.h holds per value
    if (tolerance > 0) convert.oracle().setTolerance(float(tolerance));
    return convert(grid);
}

Handle convertGrid(const openvdb::GridBase::ConstPtr& base, const NanoVdbWriteOptions& o)
{
    const auto f = openvdb::gridConstPtrCast<openvdb::FloatGrid>(base);
    if (f && o.codec != NanoVdbCodec::Float) {
        switch (o.codec) {
        case NanoVdbCodec::Fp16: return quantized<nanovdb::Fp16>(*f, 0);
        case NanoVdbCodec::Fp8: return quantized<nanovdb::Fp8>(*f, 0);
        case NanoVdbCodec::Fp4: return quantized<nanovdb::Fp4>(*f, 0);
        case NanoVdbCodec::FpN: return quantized<nanovdb::FpN>(*f, o.tolerance);
        case NanoVdbCodec::Float: break;
        }
    }
    try {
        // openToNanoVDB takes a non-const pointer but only reads the grid.
        return nanovdb::openToNanoVDB(openvdb::ConstPtrCast<openvdb::GridBase>(base));
    } catch (const std::exception& e) {
        throw InputError("grid \"" + base->getName() + "\" (" + base->valueType()
                         + ") cannot be stored as NanoVDB: " + e.what());
    }
}

} // namespace

NanoVdbCodec parseNanoVdbCodec(const std::string& word)
{
    for (NanoVdbCodec c : {NanoVdbCodec::Float, NanoVdbCodec::Fp16, NanoVdbCodec::Fp8, NanoVdbCodec::Fp4, NanoVdbCodec::FpN})
        if (word == nanoVdbCodecName(c)) return c;
    throw InputError("NanoVDB codec \"" + word + "\": expected float, fp16, fp8, fp4 or fpn");
}

const char* nanoVdbCodecName(NanoVdbCodec codec)
{
    switch (codec) {
    case NanoVdbCodec::Float: return "float";
    case NanoVdbCodec::Fp16: return "fp16";
    case NanoVdbCodec::Fp8: return "fp8";
    case NanoVdbCodec::Fp4: return "fp4";
    case NanoVdbCodec::FpN: return "fpn";
    }
    return "";
}

double nanoVdbQuantizationBound(NanoVdbCodec codec, float lo, float hi)
{
    int bits = 0;
    switch (codec) {
    case NanoVdbCodec::Fp16: bits = 16; break;
    case NanoVdbCodec::Fp8: bits = 8; break;
    case NanoVdbCodec::Fp4: bits = 4; break;
    default: return 0;
    }
    return (double(hi) - double(lo)) / (2.0 * (std::ldexp(1.0, bits) - 1.0));
}

void writeNanoVdb(const std::string& path, const openvdb::GridCPtrVec& grids, const NanoVdbWriteOptions& options)
{
    if (grids.empty()) throw InputError(path + ": no grids to write as NanoVDB");
    if (!(options.tolerance >= 0) || !std::isfinite(options.tolerance))
        throw InputError("NanoVDB tolerance must be a finite number > 0, got " + std::to_string(options.tolerance));
    std::vector<Handle> handles;
    handles.reserve(grids.size());
    for (const auto& g : grids) handles.push_back(convertGrid(g, options));
    writeAtomically(path, [&](const std::string& tmp) {
        std::ofstream os(tmp, std::ios::binary | std::ios::trunc);
        if (!os) throw IoError(tmp, "cannot open for writing");
        nanovdb::io::writeGrids<nanovdb::HostBuffer, std::vector>(os, handles, nanovdb::io::Codec::NONE);
        os.flush();
        if (!os) throw IoError(tmp, "write failed (disk full?)");
    });
}

} // namespace lskit
