"""Reading and writing: images as they come (`files`, after `image_header` has checked what
a file claims), and every file we write (disparity codecs, depth, confidence), atomically and
with the user's umask."""
