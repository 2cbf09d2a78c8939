# Offline command-line tools built on the model library.
