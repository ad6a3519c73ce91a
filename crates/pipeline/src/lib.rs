//! hifihead-pipeline: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
