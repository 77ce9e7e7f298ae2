// SPDX-License-Identifier: Apache-2.0
// lskit/sphere_set.h — many spheres as one leaf shape: the union of spheres at given points.
//
// A `spheres` scene node (a point file or inline centres, see docs/scene-format.md) becomes one
// SphereSet: a compact list of spheres (32 bytes each: centre and radius, world units before the
// node's placement) shared between copies of the shape. Its field is the sharp union of the
// spheres' exact signed distances, min_i (|p − c_i| − r_i), negative inside: computed per sphere
// with the very expression of Sphere::distance(), so a SphereSet rasterizes to the same bits as
// the same spheres given as separate `sphere` nodes under one `union`. The rasterizer never
// calls distance() for a whole set; it evaluates each sphere only where its band can reach
// (union_raster.h).
#pragma once

#include "lskit/bounds.h"
#include "lskit/primitives.h"

#include <glm/glm.hpp>

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace lskit {

struct SphereSet {
    /// The spheres (never empty; every radius > 0 and finite, every centre finite).
    std::shared_ptr<const std::vector<Sphere>> spheres;
    /// Where they came from, for messages and reports: the point file's path, or "inline".
    std::string source;

    /// Takes the spheres; throws InvalidShape when there are none (they are validated by
    /// Sphere's own constructor).
    explicit SphereSet(std::vector<Sphere> s, std::string source = "inline");

    std::size_t size() const { return spheres->size(); }
    /// min over the spheres of their signed distances (world units, negative inside). Linear in
    /// the number of spheres: meant for the few evaluations of redistancing and tests, not for
    /// rasterizing.
    double distance(const glm::dvec3& p) const;
    /// The union of the spheres' boxes.
    Bounds bounds() const { return mBounds; }

private:
    Bounds mBounds;
};

} // namespace lskit
