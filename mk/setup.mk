# mk/setup.mk -- one-time set-up of a fresh Debian/Ubuntu machine (scripts/setup.sh): the apt
# packages of APT_PACKAGES, the pinned venv in $(VENV) (requirements.txt), Unity in $(UNITY_DIR).
# Every target that needs them depends on $(STAMP_SETUP).

.PHONY: setup venv unity clean

##@ set-up
setup: $(STAMP_SETUP) ## Install apt packages, the pinned Python venv and Unity (idempotent)

$(STAMP_SETUP): requirements.txt scripts/setup.sh
	@bash scripts/setup.sh "$(VENV)" "$(UNITY_DIR)" $(APT_PACKAGES)
	@mkdir -p $(@D) && touch $@

venv: $(STAMP_SETUP) ## Alias: the Python venv in build/venv

unity: $(UNITY_DIR)/src/unity.c ## Fetch Unity into build/unity (or use UNITY_DIR=...)
$(UNITY_DIR)/src/unity.c:
	@bash scripts/fetch_unity.sh "$(UNITY_DIR)"

clean: ## Remove build outputs (keeps the venv and Unity)
	rm -rf $(BUILD)/host-* $(BUILD)/cross-* $(BUILD)/results $(BUILD)/stm32-* $(BUILD)/sil-* $(BUILD)/linux-* \
	  $(BUILD)/san $(BUILD)/coverage $(BUILD)/fuzz
