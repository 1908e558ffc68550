#include "musclerig/muscle/frame_cache.h"

#include <iterator>

#include "musclerig/muscle/rig.h"

namespace musclerig::muscle {

const char* decision_name(Decision d) {
  switch (d) {
    case Decision::Baked: return "baked";
    case Decision::Cached: return "cached";
    case Decision::Seed: return "seed";
    case Decision::Step: return "step";
    case Decision::Rest: return "rest";
    case Decision::Static: return "static";
  }
  return "?";
}

Decision FrameCache::decide(int frame, const std::vector<double>& key, bool baked) {
  if (baked) return Decision::Baked;
  const auto it = frames_.find(frame);
  if (it != frames_.end()) {
    if (same_key(it->second.key, key)) return Decision::Cached;
    frames_.clear();
  }
  if (history_free_) return Decision::Static;
  if (frame == start_) return Decision::Seed;
  if (frame > start_ && frames_.count(frame - 1)) return Decision::Step;
  return Decision::Rest;
}

void FrameCache::store(int frame, const std::vector<double>& state, const std::vector<double>& key) {
  if (history_free_ && !frames_.empty() && frames_.begin()->first != frame) {
    // The one kept frame moves to the new one, its storage reused (no allocation per frame).
    while (frames_.size() > 1) frames_.erase(std::next(frames_.begin()));
    auto kept = frames_.extract(frames_.begin());
    kept.key() = frame;
    frames_.insert(std::move(kept));
  }
  CachedFrame& f = frames_[frame];
  f.state.assign(state.begin(), state.end());  // a history-free muscle reuses the one entry's storage
  f.key.assign(key.begin(), key.end());
}

const CachedFrame* FrameCache::find(int frame) const {
  const auto it = frames_.find(frame);
  return it == frames_.end() ? nullptr : &it->second;
}

}  // namespace musclerig::muscle
