# mk/quiet.mk -- quiet build output, the Linux/Kbuild convention.
#
# By default a rule prints one short line per output ("  CC      build/.../nsm_kin.o") and hides
# the command; `make V=1 ...` prints every command in full instead (and no short lines); `make -s`
# prints neither.
# BRIEF=1 also drops the per-object lines and keeps the link lines (`make sil` builds its
# libraries that way, so that a newcomer sees the set-up and the results, not 50 objects).
#
# In a recipe:   $(call say,CC,$@)      short line, hidden under V=1
#                $(call say_obj,CC,$@)  the same, also hidden under BRIEF=1
#                $(Q)$(CC) ...          the command, shown only under V=1
# Included by the top-level Makefile and by mk/stm32.mk (which also works alone).

ifndef NSM_QUIET_MK
NSM_QUIET_MK := 1

V ?= 0
BRIEF ?=
ifeq ($(V),1)
Q :=
say = @:
say_obj = @:
else ifneq ($(findstring s,$(firstword -$(MAKEFLAGS))),)
# make -s: silent, no short lines either (as in Kbuild)
Q := @
say = @:
say_obj = @:
else
Q := @
say = @printf '  %-7s %s\n' '$(1)' '$(2)'
say_obj = $(if $(BRIEF),@:,@printf '  %-7s %s\n' '$(1)' '$(2)')
endif

endif
