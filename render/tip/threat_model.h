// Procedural threats for threat image projection: each a list of material-labelled shapes in its own frame (mm),
// rasterised later at any voxel size and pose. docs/tip.md describes every model and the sources of its sizes.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "render/core/vec_math.h"
#include "render/tip/materials.h"

namespace unveil {

enum class ShapeKind {
  kBox,       // half extents along u, v, w, edges rounded by roundingMm
  kCylinder,  // radius, along w over lengthMm (closed)
  kTube,      // like a cylinder, open at both ends: a wall of shellMm inside the radius
  kCone,      // a frustum along w: radiusMm at w = -length/2, radius2Mm at w = +length/2
  kPrism,     // a polygon in (u, v), extruded along w over lengthMm
};

// A shape in the threat's frame: centred at `center`, with orthonormal axes u, v, w.
struct ThreatShape {
  ShapeKind kind = ShapeKind::kBox;
  Vec3f center;
  Vec3f u{1, 0, 0}, v{0, 1, 0}, w{0, 0, 1};
  Vec3f halfExtentMm;   // kBox
  float roundingMm = 0.f;
  float radiusMm = 0.f;   // kCylinder, kTube, kCone
  float radius2Mm = 0.f;  // kCone
  float lengthMm = 0.f;   // kCylinder, kTube, kCone, kPrism (along w)
  std::vector<Vec2f> polygon;  // kPrism, counter-clockwise or not (even-odd rule)
  // > 0: only a wall this thick inside the surface (a closed shell; a tube's wall for kTube).
  float shellMm = 0.f;
};

// Signed distance from p (threat frame, mm) to the shape's surface: negative inside. Exact for boxes, cylinders and
// prisms, a close bound for cones (docs/tip.md).
float shapeDistance(const ThreatShape& shape, Vec3f p);
// Corners of a box that holds the shape, in the threat frame.
void shapeBounds(const ThreatShape& shape, Vec3f& lo, Vec3f& hi);

// A part of a threat. Parts are painted in order, each over the ones before it (a later part replaces what it
// covers); a part of material air carves the parts before it (a barrel's bore, a rivet hole).
struct ThreatPart {
  std::string name;
  Material material = Material::kSteel;
  ThreatShape shape;
};

struct ThreatModel {
  std::string name;         // one word, as `unveil tip render NAME` takes it
  std::string title;
  std::string description;  // what it is made of
  std::string sizeSource;   // where its sizes come from
  Material primary = Material::kSteel;  // the material projection hides it among
  std::vector<ThreatPart> parts;
  // Box of all parts in the threat frame, centred on the origin by construction.
  Vec3f boundsMinMm, boundsMaxMm;

  Vec3f sizeMm() const { return boundsMaxMm - boundsMinMm; }
  // The materials of its parts, without air and repeats, in order of first use.
  std::vector<Material> materials() const;
};

// Shapes by their ends or centres, for building models.
ThreatShape boxShape(Vec3f center, Vec3f halfExtentMm, float roundingMm = 0.f);
ThreatShape orientedBoxShape(Vec3f center, Vec3f u, Vec3f v, Vec3f halfExtentMm, float roundingMm = 0.f);
ThreatShape cylinderShape(Vec3f from, Vec3f to, float radiusMm);
ThreatShape tubeShape(Vec3f from, Vec3f to, float radiusMm, float wallMm);
ThreatShape coneShape(Vec3f from, Vec3f to, float radiusFromMm, float radiusToMm);
// A polygon given in the plane spanned by u and v (through `center`), extruded along u x v.
ThreatShape prismShape(Vec3f center, Vec3f u, Vec3f v, std::vector<Vec2f> polygon, float thicknessMm);

// Moves the parts so that the bounds are centred on the origin, and sets the bounds.
void finishThreatModel(ThreatModel& model);

// The library: shuriken, kitchen-knife, ceramic-knife, handgun, pipe-bomb, bottle.
const std::vector<ThreatModel>& threatLibrary();
// nullptr when there is no threat of that name.
const ThreatModel* findThreat(std::string_view name);
// "shuriken, kitchen-knife, ..."
std::string threatNames();

}  // namespace unveil
