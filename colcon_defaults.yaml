# colcon stops descending at the root package.xml; name both packages' paths.
build:
  base-paths: [".", "rhex_flip_msgs"]
test:
  base-paths: [".", "rhex_flip_msgs"]
list:
  base-paths: [".", "rhex_flip_msgs"]
