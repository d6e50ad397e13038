// Role and side detection from segment names.
#include <algorithm>
#include <cctype>

#include "sim/compile.h"

namespace charsim::sim {
namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool Contains(const std::string& s, const char* word) { return s.find(word) != std::string::npos; }

// Where a one-letter word "l" or "r" stands between separators (_ . - space) inside `low`, or npos.
size_t SideToken(const std::string& low) {
  auto sep = [](char c) { return c == '_' || c == '.' || c == '-' || c == ' '; };
  for (size_t i = 1; i + 1 < low.size(); ++i) {
    if ((low[i] == 'l' || low[i] == 'r') && sep(low[i - 1]) && sep(low[i + 1])) return i;
  }
  return std::string::npos;
}

}  // namespace

std::optional<RoleGuess> RoleFromName(const std::string& raw_name) {
  // Drop a namespace prefix ("mixamorig:Hips", "Character1_Hips" keeps its tail after the last
  // ':' or the "Character1_" style prefix).
  std::string name = raw_name;
  if (const size_t colon = name.rfind(':'); colon != std::string::npos) name = name.substr(colon + 1);
  if (const size_t us = name.find('_'); us != std::string::npos && Lower(name.substr(0, us)).rfind("character", 0) == 0) {
    name = name.substr(us + 1);
  }
  int side = 0;
  std::string low = Lower(name);
  // Side: words "left"/"right" anywhere, or L/R prefixes and suffixes ("LHipJoint", "lhip",
  // "l_knee", "Hand_L", "hand.l").
  auto strip = [&](size_t pos, size_t len) {
    name.erase(pos, len);
    low.erase(pos, len);
  };
  if (const size_t p = low.find("left"); p != std::string::npos) {
    side = 1;
    strip(p, 4);
  } else if (const size_t q = low.find("right"); q != std::string::npos) {
    side = -1;
    strip(q, 5);
  } else if (low.size() > 2 && (low.ends_with("_l") || low.ends_with(".l") || low.ends_with("_r") || low.ends_with(".r"))) {
    side = low.back() == 'l' ? 1 : -1;
    strip(low.size() - 2, 2);
  } else if (low.size() > 2 && (low.starts_with("l_") || low.starts_with("r_") || low.starts_with("l.") || low.starts_with("r."))) {
    side = low[0] == 'l' ? 1 : -1;
    strip(0, 2);
  } else if (name.size() > 1 && (name[0] == 'L' || name[0] == 'R') && std::isupper(static_cast<unsigned char>(name[1]))) {
    side = name[0] == 'L' ? 1 : -1;  // CMU "LHipJoint", "RThumb"
    strip(0, 1);
  } else if (const size_t t = SideToken(low); t != std::string::npos) {
    // A separate L or R word inside the name (3ds Max Biped's "Bip01_L_Thigh", "bip01-r-calf").
    side = low[t] == 'l' ? 1 : -1;
    strip(t, 1);
  } else if (low.size() > 3 && (low[0] == 'l' || low[0] == 'r')) {
    // lowercase prefixes on known limb words: "lhip", "rknee", "lefttoebase" was handled above;
    // the bones of CMU's ASF skeleton ("lfemur", "rtibia", "lhumerus", "rradius", "lfingers",
    // "rthumb") as BVH converters keep them
    static const char* kLimbWords[] = {"hip",   "knee",  "ankle",  "foot",   "toe",   "shoulder", "elbow", "wrist", "hand",  "collar",
                                       "thigh", "shin",  "arm",    "forearm", "clavicle", "leg", "uparm", "lowarm", "femur", "tibia",
                                       "fibula", "calf", "humerus", "radius", "ulna",  "finger", "thumb", "index", "middle", "ring", "pinky"};
    for (const char* w : kLimbWords) {
      if (low.compare(1, std::string::npos, w) == 0 || low.substr(1).rfind(w, 0) == 0) {
        side = low[0] == 'l' ? 1 : -1;
        strip(0, 1);
        break;
      }
    }
  }
  const std::string& n = low;
  auto guess = [&](Role r) { return RoleGuess{r, side}; };
  // Order matters: the more specific words first.
  for (const char* w : {"thumb", "index", "middle", "ring", "pinky", "finger", "pinkie"}) {
    if (Contains(n, w)) return guess(Role::kFinger);
  }
  if (Contains(n, "toe")) return guess(Role::kToe);
  if (Contains(n, "foot") || Contains(n, "ankle")) return guess(Role::kFoot);
  if (Contains(n, "hipjoint")) return guess(Role::kPelvis);
  if (Contains(n, "upleg") || Contains(n, "thigh") || Contains(n, "upperleg") || Contains(n, "femur")) return guess(Role::kThigh);
  if (Contains(n, "lowerleg") || Contains(n, "lowleg") || Contains(n, "knee") || Contains(n, "shin") || Contains(n, "calf") ||
      Contains(n, "tibia") || (Contains(n, "leg") && side != 0)) {
    return guess(Role::kShin);
  }
  if (Contains(n, "hip") && side != 0) return guess(Role::kThigh);
  if (Contains(n, "hand") || Contains(n, "wrist") || Contains(n, "palm")) return guess(Role::kHand);
  if (Contains(n, "forearm") || Contains(n, "lowerarm") || Contains(n, "lowarm") || Contains(n, "elbow") ||
      Contains(n, "radius")) {
    return guess(Role::kForearm);
  }
  if (Contains(n, "shoulder") || Contains(n, "collar") || Contains(n, "clavicle") || Contains(n, "clav")) {
    return guess(Role::kClavicle);
  }
  if (Contains(n, "arm") || Contains(n, "humerus")) return guess(Role::kUpperArm);
  if (Contains(n, "head") || Contains(n, "skull")) return guess(Role::kHead);
  if (Contains(n, "neck")) return guess(Role::kNeck);
  if (Contains(n, "chest") || Contains(n, "thorax") || Contains(n, "upperback") || Contains(n, "spine2") ||
      Contains(n, "spine3") || Contains(n, "spine1") || Contains(n, "upperchest")) {
    return guess(Role::kChest);
  }
  if (Contains(n, "spine") || Contains(n, "back") || Contains(n, "abdomen") || Contains(n, "torso") || Contains(n, "waist") ||
      Contains(n, "belly")) {
    return guess(Role::kSpine);
  }
  if (Contains(n, "hips") || Contains(n, "pelvis") || Contains(n, "hip") || n == "root") return guess(Role::kPelvis);
  return std::nullopt;
}

}  // namespace charsim::sim
