// SPDX-License-Identifier: Apache-2.0
#include "lskit/transform.h"

#include "lskit/error.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace lskit {

namespace {

/// Eigenvalues of a symmetric 3×3 matrix (closed form), ascending.
glm::dvec3 symmetricEigenvalues(const glm::dmat3& a)
{
    const double p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    const double q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    const double p2 = (a[0][0] - q) * (a[0][0] - q) + (a[1][1] - q) * (a[1][1] - q)
                      + (a[2][2] - q) * (a[2][2] - q) + 2.0 * p1;
    const double p = std::sqrt(p2 / 6.0);
    if (p <= 1e-300 * std::max(1.0, std::abs(q))) return glm::dvec3(q);
    const glm::dmat3 b = (1.0 / p) * (a - q * glm::dmat3(1.0));
    const double r = std::clamp(glm::determinant(b) / 2.0, -1.0, 1.0);
    const double phi = std::acos(r) / 3.0;
    const double e1 = q + 2.0 * p * std::cos(phi);
    const double e3 = q + 2.0 * p * std::cos(phi + 2.0 * M_PI / 3.0);
    const double e2 = 3.0 * q - e1 - e3;
    return glm::dvec3(e3, e2, e1);
}

} // namespace

Affine::Affine() : mM(1.0), mInv(1.0) {}

Affine::Affine(const glm::dmat4& m) : mM(m), mInv(glm::inverse(m))
{
    // The largest eigenvalue of a Gram matrix is accurate in closed form, the smallest is not (it
    // cancels). So σmax from LᵀL and σmin = 1/σmax(L⁻¹) from L⁻ᵀL⁻¹.
    const glm::dmat3 l(m), li(mInv);
    mSigmaMax = std::sqrt(std::max(symmetricEigenvalues(glm::transpose(l) * l).z, 0.0));
    mSigmaMin = 1.0 / std::sqrt(symmetricEigenvalues(glm::transpose(li) * li).z);
    mSimilarity = (mSigmaMax - mSigmaMin) <= 1e-9 * mSigmaMax;
}

Affine Affine::fromMatrix(const glm::dmat4& m)
{
    double largest = 0;
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) {
            if (!std::isfinite(m[c][r])) {
                std::ostringstream s;
                s << "matrix entry [" << r << "][" << c << "] is not finite";
                throw InvalidShape(s.str());
            }
            if (r < 3) largest = std::max(largest, std::abs(m[c][r]));
        }
    if (m[0][3] != 0.0 || m[1][3] != 0.0 || m[2][3] != 0.0 || m[3][3] != 1.0) {
        std::ostringstream s;
        s << "not an affine matrix: last row must be [0, 0, 0, 1], got [" << m[0][3] << ", "
          << m[1][3] << ", " << m[2][3] << ", " << m[3][3] << "]";
        throw InvalidShape(s.str());
    }
    double lin = 0;
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) lin = std::max(lin, std::abs(m[c][r]));
    const double det = glm::determinant(glm::dmat3(m));
    if (!(std::abs(det) > 1e-12 * lin * lin * lin)) {
        std::ostringstream s;
        s << "singular transform matrix (determinant " << det << ")";
        throw InvalidShape(s.str());
    }
    return Affine(m);
}

Affine Affine::fromTRS(const glm::dvec3& t, const glm::dvec3& rotDeg, const glm::dvec3& s)
{
    for (int i = 0; i < 3; ++i) {
        if (!std::isfinite(s[i]) || s[i] == 0.0) throw InvalidShape("scale must be finite and non-zero");
        if (!std::isfinite(t[i]) || !std::isfinite(rotDeg[i]))
            throw InvalidShape("translate and rotate must be finite");
    }
    const glm::dvec3 r = rotDeg * (M_PI / 180.0);
    auto rx = glm::dmat4(1.0), ry = glm::dmat4(1.0), rz = glm::dmat4(1.0);
    const double cx = std::cos(r.x), sx = std::sin(r.x), cy = std::cos(r.y), sy = std::sin(r.y);
    const double cz = std::cos(r.z), sz = std::sin(r.z);
    // GLM is column-major: m[col][row].
    rx[1][1] = cx; rx[2][1] = -sx; rx[1][2] = sx; rx[2][2] = cx;
    ry[0][0] = cy; ry[2][0] = sy; ry[0][2] = -sy; ry[2][2] = cy;
    rz[0][0] = cz; rz[1][0] = -sz; rz[0][1] = sz; rz[1][1] = cz;
    glm::dmat4 S(1.0);
    S[0][0] = s.x; S[1][1] = s.y; S[2][2] = s.z;
    glm::dmat4 T(1.0);
    T[3] = glm::dvec4(t, 1.0);
    return fromMatrix(T * rz * ry * rx * S);
}

Affine Affine::operator*(const Affine& inner) const { return Affine(mM * inner.mM); }

bool Affine::isIdentity() const { return mM == glm::dmat4(1.0); }

Bounds Affine::apply(const Bounds& b) const
{
    if (b.isEmpty()) return b;
    if (!b.isFinite()) return Bounds::infinite();
    Bounds out;
    for (int i = 0; i < 8; ++i) {
        const glm::dvec3 c((i & 1) ? b.max.x : b.min.x, (i & 2) ? b.max.y : b.min.y,
                           (i & 4) ? b.max.z : b.min.z);
        const glm::dvec3 w = apply(c);
        out.min = glm::min(out.min, w);
        out.max = glm::max(out.max, w);
    }
    return out;
}

} // namespace lskit
