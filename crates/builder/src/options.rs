//! Options of the default-model build. They are part of the cache key
//! ([`crate::cache::default_model_key`]), so they serialise completely.

use hifihead_morph::pca::Algorithm1Params;
use serde::Serialize;

/// Options of the default build.
#[derive(Clone, Debug, Serialize)]
pub struct BuildOptions {
    pub seed: u64,
    pub quick: bool,
    /// Source identities (paper: 200).
    pub identities: usize,
    /// Augmented variants per identity, mirrors included (512 → 102,400 models).
    pub variants: usize,
    pub algorithm1: Algorithm1Params,
    /// Albedo map side and population size.
    pub albedo_size: u32,
    pub albedo_samples: usize,
}

impl BuildOptions {
    /// The full build of DESIGN §5.
    pub fn full(seed: u64) -> Self {
        BuildOptions {
            seed,
            quick: false,
            identities: 200,
            variants: 512,
            algorithm1: Algorithm1Params { seed, ..Default::default() },
            albedo_size: 512,
            albedo_samples: 64,
        }
    }
    /// A small build for tests (seconds): 30 identities, 1,200 models, 64² albedo.
    pub fn quick(seed: u64) -> Self {
        BuildOptions {
            seed,
            quick: true,
            identities: 30,
            variants: 40,
            algorithm1: Algorithm1Params {
                n: 200,
                m: 10,
                max_working: 120,
                working_samples: 150,
                max_outer: Some(3),
                seed,
                ..Default::default()
            },
            albedo_size: 64,
            albedo_samples: 20,
        }
    }
    /// Whether the build replaces the hand-picked landmark embedding by the detected
    /// one ([`crate::default_model::use_detected_landmarks`]): full builds do, quick
    /// builds (for tests) do not.
    pub fn detects_landmarks(&self) -> bool {
        !self.quick
    }
}
