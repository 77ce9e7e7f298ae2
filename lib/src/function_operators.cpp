// SPDX-License-Identifier: Apache-2.0
#include "lskit/function_operators.h"

#include "lskit/error.h"

#include <cmath>
#include <limits>
#include <string>

namespace lskit {

namespace {

void checkStep(double eps)
{
    if (!(eps > 0) || !std::isfinite(eps))
        throw InputError("finite-difference step must be a finite number > 0, got " + std::to_string(eps));
}

/// Samples of f on the lattice x + ε·(i, j, k), i, j, k ∈ {−2, …, 2}, evaluated once each on demand.
class Samples {
public:
    Samples(const Field& f, const glm::dvec3& x, double eps) : mF(f), mX(x), mEps(eps)
    {
        for (bool& b : mHave) b = false;
    }
    double operator()(int i, int j, int k)
    {
        const int idx = (i + 2) * 25 + (j + 2) * 5 + (k + 2);
        if (!mHave[idx]) {
            mVal[idx] = mF(mX + mEps * glm::dvec3(i, j, k));
            mHave[idx] = true;
        }
        return mVal[idx];
    }
    /// f at the lattice point o + s·eₐ (o an integer offset).
    double at(const glm::ivec3& o) { return (*this)(o.x, o.y, o.z); }

private:
    const Field& mF;
    glm::dvec3 mX;
    double mEps;
    double mVal[125];
    bool mHave[125];
};

glm::ivec3 unit(int axis)
{
    glm::ivec3 e(0);
    e[axis] = 1;
    return e;
}

/// Central-difference gradient at lattice offset o.
glm::dvec3 gradientAt(Samples& s, const glm::ivec3& o, double eps)
{
    glm::dvec3 g;
    for (int a = 0; a < 3; ++a) g[a] = (s.at(o + unit(a)) - s.at(o - unit(a))) / (2 * eps);
    return g;
}

glm::dvec3 normalise(const glm::dvec3& g)
{
    const double len = glm::length(g);
    return len > 0 ? g / len : glm::dvec3(0.0);
}

glm::dmat3 hessianAt(Samples& s, double eps)
{
    glm::dmat3 h(0.0);
    const double f0 = s(0, 0, 0);
    for (int a = 0; a < 3; ++a) h[a][a] = (s.at(unit(a)) - 2 * f0 + s.at(-unit(a))) / (eps * eps);
    for (int a = 0; a < 3; ++a)
        for (int b = a + 1; b < 3; ++b) {
            const glm::ivec3 ea = unit(a), eb = unit(b);
            const double v = (s.at(ea + eb) - s.at(ea - eb) - s.at(-ea + eb) + s.at(-ea - eb)) / (4 * eps * eps);
            h[a][b] = h[b][a] = v;
        }
    return h;
}

/// Goldman's K = gᵀ adj(Hs) g / |g|⁴.
double gaussianFrom(const glm::dvec3& g, const glm::dmat3& hs)
{
    const double g2 = glm::dot(g, g);
    if (!(g2 > 0)) return std::numeric_limits<double>::quiet_NaN();
    // adj = det · inverse, computed from cofactors (valid for singular Hs as well).
    glm::dmat3 adj;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            const int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
            // cofactor C(r,c) with the cyclic sign trick; adj(r,c) = C(c,r)
            const double cof = hs[c1][r1] * hs[c2][r2] - hs[c2][r1] * hs[c1][r2];
            adj[r][c] = cof; // GLM [col][row]: adj(row c, col r) = C(r, c)
        }
    return glm::dot(g, adj * g) / (g2 * g2);
}

/// Nested divergence ½ Σᵢ (n_ε,ᵢ(x + ε eᵢ) − n_ε,ᵢ(x − ε eᵢ)) / 2ε.
double divergenceH(Samples& s, double eps)
{
    double div = 0;
    for (int a = 0; a < 3; ++a) {
        const glm::dvec3 np = normalise(gradientAt(s, unit(a), eps));
        const glm::dvec3 nm = normalise(gradientAt(s, -unit(a), eps));
        div += (np[a] - nm[a]) / (2 * eps);
    }
    return 0.5 * div;
}

} // namespace

glm::dvec3 fdGradient(const Field& f, const glm::dvec3& x, double eps)
{
    checkStep(eps);
    Samples s(f, x, eps);
    return gradientAt(s, glm::ivec3(0), eps);
}

glm::dvec3 fdNormal(const Field& f, const glm::dvec3& x, double eps) { return normalise(fdGradient(f, x, eps)); }

glm::dmat3 fdHessian(const Field& f, const glm::dvec3& x, double eps)
{
    checkStep(eps);
    Samples s(f, x, eps);
    return hessianAt(s, eps);
}

double fdMeanCurvature(const Field& f, const glm::dvec3& x, double eps)
{
    checkStep(eps);
    Samples s(f, x, eps);
    if (!(glm::length(gradientAt(s, glm::ivec3(0), eps)) > 0)) return std::numeric_limits<double>::quiet_NaN();
    return divergenceH(s, eps);
}

double fdGaussianCurvature(const Field& f, const glm::dvec3& x, double eps)
{
    checkStep(eps);
    Samples s(f, x, eps);
    return gaussianFrom(gradientAt(s, glm::ivec3(0), eps), hessianAt(s, eps));
}

double fdLaplacianMeanCurvature(const Field& f, const glm::dvec3& x, double eps)
{
    checkStep(eps);
    Samples s(f, x, eps);
    const glm::dmat3 h = hessianAt(s, eps);
    return 0.5 * (h[0][0] + h[1][1] + h[2][2]);
}

FdCurvature fdCurvature(const Field& f, const glm::dvec3& x, double eps)
{
    checkStep(eps);
    Samples s(f, x, eps);
    FdCurvature c;
    c.gradient = gradientAt(s, glm::ivec3(0), eps);
    c.normal = normalise(c.gradient);
    const glm::dmat3 h = hessianAt(s, eps);
    c.laplacianH = 0.5 * (h[0][0] + h[1][1] + h[2][2]);
    if (!(glm::length(c.gradient) > 0)) {
        c.H = c.K = c.k1 = c.k2 = std::numeric_limits<double>::quiet_NaN();
        return c;
    }
    c.H = divergenceH(s, eps);
    c.K = gaussianFrom(c.gradient, h);
    const double disc = std::sqrt(std::max(c.H * c.H - c.K, 0.0));
    c.k1 = c.H + disc;
    c.k2 = c.H - disc;
    return c;
}

} // namespace lskit
