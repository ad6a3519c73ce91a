//! hifihead-eval: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
