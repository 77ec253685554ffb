# Fuzz targets. By default each is a plain program (driver.c) that runs its corpus once, a
# regression test under any compiler. With -Dfuzz=true (CC=clang) they link libFuzzer
# instead; fuzz/run.sh builds them that way and fuzzes for a while.
fuzz_targets = {
  'scene' : 'fuzz_scene.c',
  'sweep' : 'fuzz_sweep.c',
  'field' : 'fuzz_field.c',
  'inverse' : 'fuzz_inverse.c',
}

foreach name, src : fuzz_targets
  if get_option('fuzz')
    exe = executable('fuzz_' + name, src, 'fuzz_common.c',
      include_directories : [inc, build_inc],
      link_with : libveinmorph,
      c_args : ['-fsanitize=fuzzer'],
      link_args : ['-fsanitize=fuzzer'],
      dependencies : deps)
    corpus_args = ['-runs=0', meson.current_source_dir() / 'corpus' / name]
  else
    exe = executable('fuzz_' + name, src, 'fuzz_common.c', 'driver.c',
      include_directories : [inc, build_inc],
      link_with : libveinmorph,
      dependencies : deps)
    corpus_args = [meson.current_source_dir() / 'corpus' / name]
  endif
  test('fuzz_corpus_' + name, exe, args : corpus_args, suite : 'fuzz', timeout : 300)
endforeach
