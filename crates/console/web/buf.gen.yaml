# The browser client of trical.v1, generated from the repository's proto/ (build.mjs runs it).
version: v2
inputs:
  - directory: ../../../proto
plugins:
  - local: ./node_modules/.bin/protoc-gen-es
    out: gen
    opt: target=ts
clean: true
