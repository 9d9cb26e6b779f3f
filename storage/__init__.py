"""Object storage: the local-directory and S3 backends, content-addressed artifacts and dataset releases."""
