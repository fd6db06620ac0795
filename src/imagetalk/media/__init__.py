"""Media stage: reading images and video frames, writing MP4 files."""
