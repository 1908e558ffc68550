// What a muscle shows at a frame: the time rules of live simulation and bakes, and the states
// kept per frame. A frame's result is a function of the frame, never of how often handlers ran:
//
// - A dynamic muscle's frame is simulated only as the next link of an unbroken chain of frames
//   from the start frame, each stepped from the one before with the rig at that frame. Handlers
//   firing again at a frame (per view layer, at motion-blur subframes) reuse it.
// - A cached frame is reused only if the drive it was made with (its key) equals the drive now.
//   When it does not, the rig or the parameters changed, and frames not yet revisited may be stale
//   too: the whole live chain is dropped, to be simulated again from the start frame.
// - A frame that is neither cached nor next in the chain (a jump ahead) invents no motion: the
//   muscle shows its rest shape placed on the current action line, and nothing is cached.
// - A history-free (quasi-static) muscle has no chain: every frame is solved from its own drive
//   alone, so any frame, in any order, is solved as it comes. Only the last frame is kept, for
//   handlers firing again at it.
// - A bake (the same chain, simulated ahead and stored) takes precedence over live frames. A baked
//   frame whose drive no longer matches is reported stale, and is still shown, as Blender shows
//   protected point caches.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace musclerig::muscle {

enum class Decision { Baked, Cached, Seed, Step, Rest, Static };
const char* decision_name(Decision d);  // "baked", "cached", "seed", "step", "rest", "static"

// A kept frame: the muscle's whole state after it (flat, MuscleState) and what it was made with.
struct CachedFrame {
  std::vector<double> state;
  std::vector<double> key;
};

class FrameCache {
 public:
  FrameCache(int start = 1, bool history_free = false) : start_(start), history_free_(history_free) {}
  int start() const { return start_; }
  bool history_free() const { return history_free_; }
  // The decision at integer `frame` with this drive key; drops the live chain when a kept frame's
  // key no longer matches. `baked`: the frame is in the muscle's bake.
  Decision decide(int frame, const std::vector<double>& key, bool baked);
  // Keeps a frame (a history-free cache keeps only the last one).
  void store(int frame, const std::vector<double>& state, const std::vector<double>& key);
  const CachedFrame* find(int frame) const;
  const std::map<int, CachedFrame>& frames() const { return frames_; }
  void clear() { frames_.clear(); }

 private:
  int start_;
  bool history_free_;
  std::map<int, CachedFrame> frames_;
};

}  // namespace musclerig::muscle
