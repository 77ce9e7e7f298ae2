// SPDX-License-Identifier: Apache-2.0
// lskit/accuracy_report.h — the accuracy sweep's results (accuracy.h) as text: a Markdown report,
// CSV and JSON. The functions return strings (or write to a stream); they never print.
//
// Markdown: a heading with the version, the steps and the run time; the surfaces; a summary table
// of the max mean-curvature error of central2 and central4 per surface and voxel size (each cell
// "central2 / central4 (ratio central2 ÷ central4)"); for the grid operators the sample counts and,
// per quantity, an L∞ and an RMS table; for the function operators an L∞ table per quantity.
// Then, when measured, the level-set operations against their exact answers (one row per case:
// operation, shape, path, exact answer, voxels, max / mean / RMS error in voxels); and the warped
// shapes against their references (warp_accuracy.h: warp, shape, reference, φ voxels, max and
// RMS in voxels, H voxels, max and RMS in 1/length, the largest |H_ref|).
// Errors are printed as %.2e, observed orders as %.2f in parentheses, "—" where not measured.
//
// CSV: header `surface,operator,kind,step,samples,missing,quantity,unit,max,rms,order_max,order_rms`
// and one row per series, level and quantity (in report order); numbers as %.9g, empty where not
// measured (NaN); the level-set operations follow as rows with surface = the shape, operator = the
// operation, kind level_set_op_scene or level_set_op_grid, step = the voxel size, samples = the
// voxels compared, quantity `distance`, unit `voxel` (max and RMS; no orders); the warped shapes
// as two rows each, surface = the shape, operator = the warp, kind `warp`, quantity `distance`
// (unit voxel) and `mean_curvature` (unit 1/length). JSON: {creator, seconds, settings{levels, coarsest, voxel_sizes, epsilons,
// function_samples, surfaces, operators}, series[{surface, description, operator, kind,
// levels[{step, samples, missing, seconds, errors{<quantity>: {max, rms, order_max, order_rms}}}]}],
// level_set_ops[{operation, shape, path, exact, voxel_size, voxels, max, mean, rms}] (voxels),
// warps[{warp, shape, reference, voxel_size, distance{voxels, max, rms} (voxels),
// mean_curvature{voxels, max, rms, reference_max} (1/length)}]},
// null where not measured, indented by 2.
#pragma once

#include "lskit/accuracy.h"

#include <iosfwd>
#include <string>
#include <vector>

namespace lskit {

enum class AccuracyReportFormat { Markdown, Csv, Json };

/// One cell of the summary: the max mean-curvature error (1/length) of central2 and central4 at
/// one voxel size, and their ratio central2 / central4 (how many times smaller central4's is).
struct AccuracySummaryCell {
    double voxelSize;
    double central2;
    double central4;
    double ratio;
};

/// One row of the summary: a surface for which both central2 and central4 were run.
struct AccuracySummaryRow {
    TestSurface surface;
    std::vector<AccuracySummaryCell> cells; ///< one per voxel size, coarsest first
};

/// The summary table's values (empty when no surface has both central2 and central4).
std::vector<AccuracySummaryRow> accuracySummary(const AccuracyReport& report);

void writeAccuracyMarkdown(std::ostream& out, const AccuracyReport& report);
void writeAccuracyCsv(std::ostream& out, const AccuracyReport& report);
void writeAccuracyJson(std::ostream& out, const AccuracyReport& report);

/// The report in `format` as one string.
std::string formatAccuracyReport(const AccuracyReport& report, AccuracyReportFormat format);

} // namespace lskit
