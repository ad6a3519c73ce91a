//! hifihead-synth: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
