// SPDX-License-Identifier: Apache-2.0
// lskit/accuracy_plot.h — the accuracy sweep (accuracy.h) as a log-log convergence plot.
//
// Four panels of L∞ error against step, both axes logarithmic (decades): (a) grid mean curvature
// H (1/length), (b) grid normal angle (rad), (c) grid Gaussian curvature K (1/length²), each
// against the voxel size h; (d) the function operators' H against ε, the divergence form and the
// Laplacian form ½∇²f. Colour is the surface; the marker is the operator, one marker per operator
// (and per form in (d)) used in every panel and never for two things; central4 is drawn thicker.
// Dashed grey lines are reference slopes (error ∝ step^s) with a label each, placed where it
// covers no data point, curve segment or other label. A legend on the right names colours and
// markers. Errors below 1e-9 × the panel's largest one (round-off) are not drawn.
#pragma once

#include "lskit/accuracy.h"
#include "lskit/image.h"

#include <vector>

namespace lskit {

enum class PlotMarker { Circle, Square, Triangle, Diamond, Cross, Plus, InvertedTriangle };

/// The marker of `method`'s curves; `laplacianForm` picks the function operators' ½∇²f curves of
/// panel (d) (ignored for grid methods). Distinct for every (method, form) pair.
PlotMarker accuracyPlotMarker(AccuracyMethod method, bool laplacianForm = false);

/// A pixel rectangle, inclusive corners.
struct PlotBox {
    int x0, y0, x1, y1;
};

struct AccuracyPlot {
    Image image;                      ///< the picture (1580 × 920 pixels)
    std::vector<PlotBox> slopeLabels; ///< where the slope labels were drawn (empty without a font)
};

/// Draws the plot of `report`. Needs a font for the labels (image.h); without one the picture has
/// curves, axes and markers only.
AccuracyPlot drawAccuracyPlot(const AccuracyReport& report);

} // namespace lskit
