// SPDX-License-Identifier: Apache-2.0
// lskit/transform.h — affine placement of shapes in world space.
//
// A scene node's `transform` maps the node's local coordinates to world coordinates:
// world = M · local. The scene form {"translate", "rotate", "scale"} composes M = T · R · S
// (scale first, then rotate about x, then y, then z, in degrees, then translate); the
// {"matrix"} form gives M directly (row-major 4×4, last row 0 0 0 1).
//
// A similarity (rotation, translation and one uniform scale s) keeps signed distances exact up to
// the factor s. Any other affine map (non-uniform scale, shear) does not: shapes placed by one are
// rasterized from a conservative distance bound and then redistanced (see rasterize.h).
#pragma once

#include "lskit/bounds.h"

#include <glm/glm.hpp>

namespace lskit {

class Affine {
public:
    /// The identity.
    Affine();

    /// From a 4×4 affine matrix in GLM's column-major layout (m[3] is the translation column).
    /// Throws InvalidShape when the matrix is not affine (last row not 0 0 0 1), has a non-finite
    /// entry, or is singular (|det| below 1e-12 of the cube of its largest entry).
    static Affine fromMatrix(const glm::dmat4& m);

    /// scale → rotate (degrees about x, then y, then z) → translate. Throws InvalidShape for a
    /// zero or non-finite scale.
    static Affine fromTRS(const glm::dvec3& translate, const glm::dvec3& rotateDegrees,
                          const glm::dvec3& scale);

    /// this ∘ inner: first `inner`, then this.
    Affine operator*(const Affine& inner) const;

    glm::dvec3 apply(const glm::dvec3& local) const { return glm::dvec3(mM * glm::dvec4(local, 1.0)); }
    glm::dvec3 applyInverse(const glm::dvec3& world) const
    {
        return glm::dvec3(mInv * glm::dvec4(world, 1.0));
    }
    /// Direction (no translation) mapped local → world.
    glm::dvec3 applyLinear(const glm::dvec3& v) const { return glm::dmat3(mM) * v; }

    const glm::dmat4& matrix() const { return mM; }
    const glm::dmat4& inverse() const { return mInv; }

    bool isIdentity() const;
    /// True for rotation + translation + one uniform scale (reflections included), to a relative
    /// tolerance of 1e-9: then distances scale exactly by scale().
    bool isSimilarity() const { return mSimilarity; }
    /// Smallest and largest singular values of the linear part: a local distance d maps to a
    /// world distance between sigmaMin()·d and sigmaMax()·d.
    double sigmaMin() const { return mSigmaMin; }
    double sigmaMax() const { return mSigmaMax; }
    /// The uniform scale of a similarity (its singular value); sigmaMin() otherwise.
    double scale() const { return mSigmaMin; }

    /// World bounds of the image of a local box (the box of its eight transformed corners).
    Bounds apply(const Bounds& local) const;

private:
    explicit Affine(const glm::dmat4& m);
    glm::dmat4 mM, mInv;
    double mSigmaMin = 1, mSigmaMax = 1;
    bool mSimilarity = true;
};

} // namespace lskit
