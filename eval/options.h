#pragma once
// The eval section of a run config (eval.*) as plain values; defaults are the schema's.

namespace roadfuse::eval {

struct EvalOptions {
  bool bev = true;    // also score in bird's-eye view where calib has Tr_cam_to_road
  int pictures = 8;   // overlays and PR curves of the first N test frames
};

}  // namespace roadfuse::eval
