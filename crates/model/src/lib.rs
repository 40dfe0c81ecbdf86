//! The EgoPAT3Dv2 network (hand and fusion MLPs, LSTM or causal Transformer with a learned
//! initial state, x/y/z/hand/time heads), its decoding, losses and post-processing; EgoPAT3D's
//! point-cloud network on PointConv.

pub mod backbone;
pub mod error;
pub mod fast;
pub mod hand;
pub mod hand_depth;
pub mod head;
pub mod loss;
pub mod mlp;
pub mod model;
pub mod network;
pub mod ops;
pub mod output;
pub mod pointcloud;
pub mod pointconv;
pub mod positional;
pub mod post;
pub mod temporal;
pub mod weights;
